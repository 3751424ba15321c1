"""Hostile input to ``cartpos study``: malformed study files, seed ranges, grids and sizes.

Each case is refused with exit code 2 and one line naming the bad value, and leaves the
working folder as it was (no store, no report, no export); where a store and a study file
exist they are left byte for byte. See ``tests/hostile.py``.
"""

from __future__ import annotations

import pytest

from hostile import TINY_TOML, refused

COMMANDS = {
    "run": ["--no-progress", "--engine", "reference"],
    "status": [],
    "report": [],
    "export": ["--format", "csv"],
}
"""Every ``study`` command that reads a study file, with the options each needs."""


def _replace(old: str, new: str) -> str:
    assert old in TINY_TOML, old
    return TINY_TOML.replace(old, new, 1)


BAD_FILES = [
    ("unknown-top", "colour = 3\n" + TINY_TOML, r"unknown key 'colour'"),
    ("no-name", _replace('name = "tiny"\n', ""), "name must be a string"),
    ("bad-name", _replace('name = "tiny"', 'name = "../etc"'), "name must be a string of"),
    ("name-int", _replace('name = "tiny"', "name = 3"), "name must be a string"),
    ("no-seeds", _replace('seeds = "0:3"\n', ""), "seeds is missing"),
    ("seeds-int", _replace('seeds = "0:3"', "seeds = 3"), "seeds must be a string"),
    ("seeds-reversed", _replace('seeds = "0:3"', 'seeds = "3:0"'), "reversed or empty"),
    ("seeds-underscore", _replace('seeds = "0:3"', 'seeds = "0:1_0"'), "only the digits"),
    ("seeds-spaces", _replace('seeds = "0:3"', 'seeds = " 0 : 2 "'), "only the digits"),
    ("seeds-arabic", _replace('seeds = "0:3"', 'seeds = "\u0660:\u0663"'), "only the digits"),
    ("seeds-huge", _replace('seeds = "0:3"', 'seeds = "0:99999999999999999999"'),
     r"seeds must be <= 2\*\*63 - 1"),
    ("title-int", TINY_TOML.replace('seeds = "0:3"', 'seeds = "0:3"\ntitle = 5'),
     "title must be a string"),
    ("chunk-zero", _replace('seeds = "0:3"', 'seeds = "0:3"\nchunk_size = 0'),
     "chunk_size must be an integer >= 1"),
    ("chunk-bool", _replace('seeds = "0:3"', 'seeds = "0:3"\nchunk_size = true'),
     "chunk_size must be an integer >= 1"),
    ("base-unknown", _replace("samples = 2", "samples = 2\nbogus = 1"), "unknown key 'bogus'"),
    ("base-type", _replace("samples = 2", 'samples = "two"'), "samples must be an integer"),
    ("base-float-int", _replace("samples = 2", "samples = 2.5"), "samples must be an integer"),
    ("steps-zero", _replace("steps = 5", "steps = 0"), "steps must be >= 1"),
    ("lr-string", _replace("samples = 2", 'samples = 2\nlr = "fast"'), "lr must be a number"),
    ("lr-range", _replace("samples = 2", "samples = 2\nlr = 7.0"), "lr must lie in"),
    ("dt-negative", _replace("samples = 2", "samples = 2\ndt = -0.2"), "dt must be > 0"),
    ("alpha-positive", _replace("samples = 2", "samples = 2\nalpha = 0.5"), "alpha must be < 0"),
    ("target-outside", _replace("samples = 2", "samples = 2\ntarget = 99.0"),
     "target must lie within"),
    ("integrator", _replace("samples = 2", 'samples = 2\nintegrator = "rk9"'),
     "unknown integrator 'rk9'"),
    ("voltages-one", _replace("samples = 2", "samples = 2\nvoltages = [1.0]"),
     "voltages must be at least two"),
    ("voltages-text", _replace("samples = 2", 'samples = 2\nvoltages = "lots"'),
     "bad voltage set"),
    ("reward-unknown", _replace('reward = "quadratic"', 'reward = "R9"'), "unknown reward 'R9'"),
    ("reward-module", _replace('reward = "quadratic"', 'reward = "no_such_mod_x:f"'),
     "cannot import module 'no_such_mod_x'"),
    ("reward-form", _replace('reward = "quadratic"', 'reward = "a b:c"'), "bad reward"),
    ("expr-bad", _replace('reward = "quadratic"', 'reward_expr = "x_next +"'), "reward_expr|expr"),
    ("expr-name", _replace('reward = "quadratic"', 'reward_expr = "__import__(1)"'),
     "__import__|unknown|not allowed"),
    ("expr-and-reward", _replace('reward = "quadratic"', 'reward = "quadratic"\n'
                                 'reward_expr = "-x_next"'), "not both"),
    ("arm-no-name", _replace('name = "R3"\n', ""), "every arm needs a name"),
    ("arm-same-name", _replace('name = "R3"', 'name = "R1"'), "two arms are named 'R1'"),
    ("arm-same-config", _replace('reward = "sparse"', 'reward = "R1"'), "have the same config"),
    ("arm-unknown", _replace('name = "R3"', 'name = "R3"\ncolour = 1'), "unknown key 'colour'"),
    ("exit-within", _replace('name = "R3"', 'name = "R3"\nexit_within = 99'),
     "exit_within 99 exceeds steps 5"),
    ("grid-empty", TINY_TOML + "[grid]\nlr = []\n", "the grid entry is empty"),
    ("grid-scalar", TINY_TOML + "[grid]\nlr = 0.1\n", "a grid entry must be a list"),
    ("grid-repeat", TINY_TOML + "[grid]\nlr = [0.1, 0.1]\n", "repeats a value"),
    ("grid-and-base", TINY_TOML + "[grid]\nsamples = [2, 3]\n",
     "both in \\[base\\] and in \\[grid\\]"),
    ("grid-unknown", TINY_TOML + "[grid]\ncolour = [1, 2]\n", "unknown key 'colour'"),
    ("grid-huge", TINY_TOML + "[grid]\n" + "".join(
        f"{k} = [{', '.join(str(v) for v in vals)}]\n" for k, vals in (
            ("lr", [0.01 * i for i in range(1, 41)]), ("gamma", [0.02 * i for i in range(1, 41)]),
            ("n_train", list(range(1, 41))))), r"has 128,000 cells .* more than the 10,000"),
    ("strata-unknown", _replace('seeds = "0:3"', 'seeds = "0:3"\nstrata = ["lr"]'),
     "not a \\[grid\\] key"),
    ("measure-unknown", TINY_TOML + "colour = 1\n", "unknown key 'colour'"),
    ("eval-carts", _replace("eval_carts = [[-1.01, 10.0]]", "eval_carts = [[1, 2, 3]]"),
     "eval_carts must be a list of"),
    ("eval-unstable", _replace("eval_carts = [[-1.01, 10.0]]", "eval_carts = [[-100.0, 10.0]]"),
     "eval cart"),
    ("toml", "name = \n", "not valid TOML"),
    ("toml-garbage", "[[[\n", "not valid TOML"),
]
"""Malformed study files: (id, text, what the message says)."""

BINARY_FILES = [
    ("latin1", "name = \"caf\xe9\"\n".encode("latin-1"), r"not UTF-8 text \(byte 0xe9"),
    ("binary", bytes(range(256)) * 4, "not UTF-8 text|not valid TOML"),
    ("nul", b"name = \"x\0\"\n", "not valid TOML|not UTF-8"),
    ("png", b"\x89PNG\r\n\x1a\n" + b"\0" * 64, r"not UTF-8 text \(byte 0x89"),
]
"""Study files that are not text at all."""

BAD_SEEDS = ["0:1_0", " 0 : 2 ", "0: 2", "\u0660:\u0663", "0:\uff13", "+0:3", "0x0:0x10", "1e3:2e3",
             "0:3:1", "0", ":5", "5:", "", "3:3", "5:2", "-1:5", "0:99999999999999999999",
             "0:3\n", "a:b"]
"""Seed ranges every command must refuse (the strict grammar: ASCII digits, one colon)."""


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("case, text, match", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_malformed_study_file(case, text, match, command, capsys, folder):
    f = folder / "bad.toml"
    f.write_text(text, encoding="utf-8")
    refused(["study", command, str(f), *COMMANDS[command]], match, capsys, folder, keep=[f])


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("case, data, match", BINARY_FILES, ids=[c[0] for c in BINARY_FILES])
def test_binary_study_file(case, data, match, command, capsys, folder):
    f = folder / "bad.toml"
    f.write_bytes(data)
    refused(["study", command, str(f), *COMMANDS[command]], match, capsys, folder, keep=[f])


@pytest.mark.parametrize("command", COMMANDS)
def test_a_folder_as_study_file(command, capsys, folder):
    (folder / "dir.toml").mkdir()
    refused(["study", command, "dir.toml", *COMMANDS[command]],
            "study file 'dir.toml' is a folder; give a study file", capsys, folder)


@pytest.mark.parametrize("command", COMMANDS)
def test_a_missing_study_file(command, capsys, folder):
    refused(["study", command, "nope.toml", *COMMANDS[command]],
            r"study file 'nope.toml' not found \(built-in studies:", capsys, folder)


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("seeds", BAD_SEEDS)
def test_bad_seed_option(seeds, command, capsys, folder):
    f = folder / "tiny.toml"
    f.write_text(TINY_TOML)
    refused(["study", command, str(f), f"--seeds={seeds}", *COMMANDS[command]],
            r"--seeds .*(only the digits|reversed or empty|>= 0|<= 2\*\*63)", capsys, folder,
            keep=[f])


@pytest.mark.parametrize("case, change, match", [
    ("steps", ("steps = 5", "steps = 1000000000"), "needs about .* of memory"),
    ("samples", ("samples = 2", "samples = 1000000000"), "needs about .* of memory"),
    ("rounds", ("rounds = 2", "rounds = 1000000000"), "needs about .* of memory"),
    ("seeds", ('seeds = "0:3"', 'seeds = "0:1000000000000"'),
     r"2,000,000,000,000 missing runs\) into its store writes about .* PB"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_sizes_that_cannot_fit_are_refused_before_the_store(case, change, match, capsys, folder,
                                                            monkeypatch):
    monkeypatch.setenv("CARTPOS_MEMORY_LIMIT", "4G")
    f = folder / "big.toml"
    f.write_text(_replace(*change))
    refused(["study", "run", str(f), "--no-progress", "--engine", "reference"], match, capsys,
            folder, keep=[f])


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_status_report_export_take_a_huge_seed_range_in_their_stride(capsys, folder):
    """--seeds 0:10**10 over a store of 6 runs: no MemoryError, and no set of 10**10 seeds."""
    from cartpos.cli.main import main

    f = folder / "tiny.toml"
    f.write_text(TINY_TOML)
    assert main(["study", "run", str(f), "--no-progress", "--engine", "reference"]) == 0
    huge = ["--seeds", "0:10000000000"]
    assert main(["study", "status", str(f), *huge]) == 0
    assert "6 of 20000000000 runs done" in capsys.readouterr().out
    assert main(["study", "export", str(f), "--format", "csv", *huge]) == 0
    assert len((folder / "results" / "tiny.csv").read_text().splitlines()) == 7
    assert main(["study", "report", str(f), *huge]) == 0
    assert "report of 6 of 20000000000 runs" in capsys.readouterr().out


@pytest.mark.parametrize("seeds", BAD_SEEDS)
def test_bad_seed_option_of_train(seeds, capsys, folder):
    """``train --seeds`` takes the same one parser, so the same grammar."""
    refused(["train", f"--seeds={seeds}", "--json", "--no-progress"],
            r"--seeds .*(only the digits|reversed or empty|>= 0|<= 2\*\*63)", capsys, folder)


@pytest.mark.parametrize("case, make, match", [
    ("foreign", lambda d: (__import__("sqlite3").connect(d / "f.db").execute(
        "CREATE TABLE t (x)"), "f.db")[1], "not a cartpos study store"),
    ("text", lambda d: ((d / "t.sqlite").write_text("not a store\n"), "t.sqlite")[1],
     "is not a SQLite database"),
    ("device", lambda d: "/dev/null", "is not a regular file"),
], ids=["foreign", "text", "device"])
def test_reproduce_refuses_a_bad_store_and_leaves_no_out(case, make, match, capsys, folder):
    store = make(folder)
    keep = [folder / store] if (folder / store).is_file() else []
    refused(["reproduce", "--seeds", "2", "--out", "rr", "--store", store, "--no-progress"],
            match, capsys, folder, keep=keep)

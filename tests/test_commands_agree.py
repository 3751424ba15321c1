"""Every command speaks one argument vocabulary (issue 17): the same option means the same thing,
is checked by the same code and refused with the same line; results go to stdout."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from cartpos.cli.main import build_parser
from cartpos.errors import UnknownNameError
from cartpos.learn.single_run import ENGINES, engine_word, train
from cartpos.learn.train_config import TrainConfig
from conftest import TINY_ARGS, TINY_BUDGET, run_main


def _parsers(parser: argparse.ArgumentParser, prefix: str = ""):
    yield prefix or "cartpos", parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, f"{prefix} {name}".strip())


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {o: a for a in parser._actions for o in a.option_strings}


@pytest.fixture
def captured(monkeypatch):
    """Run ``reproduce`` up to its work: the :class:`Settings` it would run, not the run."""
    import cartpos.report.build as build

    seen = []

    def fake(settings, out, **kwargs):
        seen.append(settings)
        raise KeyboardInterrupt  # stop before any work (exit 130, nothing kept)

    monkeypatch.setattr(build, "reproduce", fake)
    return seen


# ---------------------------------------------------------------------- one vocabulary
def test_help_is_plain_words_on_every_command():
    for name, parser in _parsers(build_parser()):
        text = parser.format_help()
        assert "``" not in text, name
        assert not re.search(r":(mod|func|class|data|meth|attr):", text), name
        assert "`" not in text, name


def test_cartpos_help_does_not_import_the_engine():
    code = ("import sys\nfrom cartpos.cli.main import main\ntry:\n    main(['--help'])\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numba', 'cartpos.learn.engine', 'torch', 'scipy', 'ray') "
            "if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert "train a Q-learning agent" in res.stdout
    assert res.stdout.strip().splitlines()[-1] == "[]"


def test_no_command_spells_an_option_the_old_way():
    for name, parser in _parsers(build_parser()):
        opts = _options(parser)
        if "--integrators" in opts:  # the old spelling is accepted, never shown
            assert opts["--integrators"].help == argparse.SUPPRESS, name
            assert "--integrator" in opts, name
        if "--seeds" in opts:
            assert opts["--seeds"].type is None, name  # parsed by cli.common, not argparse
        if "--engine" in opts:
            assert opts["--engine"].default == "auto" and opts["--engine"].choices is None, name


def test_one_engine_vocabulary():
    assert ENGINES == ("auto", "compiled", "reference")
    assert engine_word("fast") == "compiled" and engine_word("auto") == "auto"
    with pytest.raises(UnknownNameError, match="unknown engine 'warp'; allowed: 'auto', "
                                               "'compiled', 'reference'"):
        engine_word("warp")
    c = TrainConfig(**TINY_BUDGET, seed=4)
    runs = [train(c, engine=e) for e in ("reference", "compiled", "fast", "auto")]
    for r in runs[1:]:
        assert np.array_equal(r.q, runs[0].q)
        assert np.array_equal(r.learning_curve, runs[0].learning_curve)


def test_train_names_its_engine_in_the_one_vocabulary(capsys):
    for word, said in (("fast", "compiled"), ("compiled", "compiled"), ("auto", "compiled"),
                       ("reference", "reference")):
        code, out, _ = run_main(capsys, "train", *TINY_ARGS, "--seeds", "0:2", "--engine",
                                word, "--json")
        assert code == 0 and json.loads(out)["engine"] == said, word
    code, out, _ = run_main(capsys, "train", *TINY_ARGS, "--seed", "0", "--engine", "fast",
                            "--out", "/dev/null/x")
    assert code == 2


def test_study_run_takes_the_same_words(capsys, tmp_path):
    code, _, err = run_main(capsys, "study", "run", "paper", "--seeds", "0:1", "--store",
                            str(tmp_path / "s.sqlite"), "--engine", "warp")
    assert code == 2 and "unknown engine 'warp'; allowed: 'auto', 'reference'" in err
    code, _, err = run_main(capsys, "study", "run", "paper", "--seeds", "0:1", "--store",
                            str(tmp_path / "s.sqlite"), "--chunk-size", "0")
    assert code == 2 and err.endswith("--chunk-size must be an integer >= 1, got 0\n")
    assert not (tmp_path / "s.sqlite").exists()


# ---------------------------------------------------------------------- --seeds and --integrator
@pytest.mark.parametrize("spec, message", [
    ("x", "--seeds must be 'A:B' with integers (B exclusive), got 'x' (only the digits 0-9 "
          "and one ':'; no spaces, signs or '_')"),
    ("5:5", "--seeds '5:5' is reversed or empty: need A < B"),
    ("-1:3", "--seeds '-1:3': seeds must be >= 0"),
])
def test_seeds_are_refused_alike_by_every_command(capsys, tmp_path, spec, message):
    seeds = f"--seeds={spec}"  # "=": a spec starting with "-" is not an option
    argvs = [["train", *TINY_ARGS, "--json", seeds],
             ["study", "status", "paper", "--store", str(tmp_path / "s.sqlite"), seeds],
             ["reproduce", "--out", str(tmp_path / "r"), seeds]]
    for argv in argvs:
        code, out, err = run_main(capsys, *argv)
        assert code == 2 and out == "", argv
        assert err.count("\n") == 1 and err.rstrip().endswith(message), (argv, err)
    assert not (tmp_path / "r").exists()


def test_reproduce_seeds_n_is_0_to_n(captured, capsys, tmp_path):
    for spec in ("3", "0:3"):
        assert run_main(capsys, "reproduce", "--out", str(tmp_path / spec), "--seeds", spec,
                        "--no-progress").code == 130
    assert [s.seeds for s in captured] == [3, 3]


def test_reproduce_integrator_is_repeatable(captured, capsys, tmp_path):
    for extra in (["--integrator", "euler", "--integrator", "exact"],
                  ["--integrator", "euler,exact"],
                  ["--integrators", "euler", "exact"]):  # the old spelling
        run_main(capsys, "reproduce", "--out", str(tmp_path / "r"), "--seeds", "2", *extra)
    run_main(capsys, "reproduce", "--out", str(tmp_path / "r"), "--seeds", "2")
    assert [s.integrators for s in captured] == [("euler", "exact")] * 3 + [
        ("paper-code", "euler", "exact")]


# ---------------------------------------------------------------------- the same checks
SHARED = [
    (["--seed", "-1"], "--seed must be >= 0 and <= 2**63 - 1, got -1"),
    (["--seeds", "4:2"], "--seeds '4:2' is reversed or empty: need A < B"),
    (["--steps", "0"], "--steps must be an integer >= 1, got 0"),
    (["--integrator", "rk4"], "unknown integrator 'rk4'"),
    (["--engine", "warp"], "unknown engine 'warp'"),
    (["--voltages", "1"], "--voltages: voltages must be at least two distinct finite values"),
    (["--dt", "-1"], "dt must be > 0 s, got -1.0"),
]


@pytest.mark.parametrize("argv, message", SHARED)
def test_every_agent_gets_the_shared_checks(capsys, tmp_path, argv, message):
    """``train --agent dqn`` is refused exactly as the tabular agent is, before any work."""
    lines = set()
    for agent in ("tabular", "dqn"):
        out = tmp_path / agent
        code, stdout, err = run_main(capsys, "train", "--agent", agent, "--out", str(out),
                                     "--json", *argv)
        assert code == 2 and stdout == "" and not out.exists(), agent
        assert err.count("\n") == 1 and message in err, (agent, err)
        lines.add(err)
    assert len(lines) == 1


@pytest.mark.parametrize("argv, message", [a for a in SHARED if a[0][0] in (
    "--steps", "--integrator", "--dt")])
def test_control_and_optimal_give_the_same_lines(capsys, argv, message):
    errs = []
    for command in ("train", "control", "optimal"):
        extra = ["--json"] if command == "train" else []
        code, _, err = run_main(capsys, command, *extra, *argv)
        assert code == 2 and message in err, (command, err)
        errs.append(err.split(": error: ", 1)[1])
    assert len(set(errs)) == 1


# ---------------------------------------------------------------------- stdout and stderr
def test_results_on_stdout_progress_and_notices_on_stderr(capsys, tmp_path):
    code, out, err = run_main(capsys, "train", *TINY_ARGS, "--seed", "0", "--out",
                              str(tmp_path / "one"))
    assert code == 0 and out.startswith("trained R3 (sparse) with euler (default)")
    assert "greedy rollout" in out and "trained" not in err
    code, out, err = run_main(capsys, "train", *TINY_ARGS, "--seeds", "0:3", "--out",
                              str(tmp_path / "many"))
    assert code == 0 and "median [95% interval] over runs:" in out and "trained" not in err
    # --jsonl: stdout is the runs, one JSON line each; the summary is a notice
    code, out, err = run_main(capsys, "train", *TINY_ARGS, "--seeds", "0:3", "--jsonl")
    assert [json.loads(line)["seed"] for line in out.splitlines()] == [0, 1, 2]
    assert "median [95% interval] over runs:" in err
    for argv in (["control"], ["optimal", "--steps", "4", "--no-continuous", "--no-timings"],
                 ["study", "status", "paper", "--store", str(tmp_path / "s.sqlite")]):
        code, out, err = run_main(capsys, *argv)
        assert code == 0 and out and err == "", argv

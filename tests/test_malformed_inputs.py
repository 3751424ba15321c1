"""Malformed input to every command: exit 2, one line naming the value, no traceback, no file.

Every case runs the command line in an empty working folder with ``--out`` (where the command
has one) pointing into it, and checks that the folder is still empty afterwards: the input is
refused before any work, and nothing is created, not even an empty ``--out``.
"""

from __future__ import annotations

import re

import pytest

from cartpos.cli.main import main

LONG = "n" * 300
"""A folder name longer than NAME_MAX (255)."""

BIG = str(2**70)

TRAIN = [
    (["--seeds", f"{BIG}:{2**70 + 2}"], r"--seeds '\d+:\d+': seeds must be <= 2\*\*63 - 1"),
    (["--seed", BIG], rf"--seed must be >= 0 and <= 2\*\*63 - 1, got {BIG}"),
    (["--seed", "-3"], "--seed must be >= 0"),
    (["--seeds", "5:5"], "--seeds '5:5' is reversed or empty: need A < B"),
    (["--seeds=-1:5"], "--seeds '-1:5': seeds must be >= 0"),
    (["--seeds", "x"], "--seeds must be 'A:B' with integers"),
    (["--out", LONG], "has a name of 300 bytes"),
    (["--out", ""], "--out must not be empty"),
    (["--out", "a/" + LONG + "/b"], "has a name of 300 bytes"),
    (["--out", "x" * 250 + "/" + "/".join(["y" * 250] * 16)], "bytes long"),
    (["--voltages", "3"], r"--voltages: voltages must be at least two distinct finite values, "
                          r"got \(3.0,\)"),
    (["--voltages", "1,1"], r"got \(1.0, 1.0\)"),
    (["--voltages", "nan,1"], r"got \(nan, 1.0\)"),
    (["--voltages", ""], "--voltages: bad voltage set ''"),
    (["--voltages", "step:1e-6"], "needs about .* TB of memory"),
    (["--voltages", "step:1e-15"], r"and 1e\+16 voltages needs about .* EB of memory"),
    (["--voltages", "step:0.3"], "voltage step 0.3 does not divide"),
    (["--target", "50"], r"target must lie within the bounds \[-10.0, 20.0\], got 50.0"),
    (["--target", "nan"], "target must be finite, got nan"),
    (["--x0", "25"], "x0 must lie within the bounds"),
    (["--alpha", "nan"], "alpha must be finite"),
    (["--alpha", "0.5"], r"alpha must be < 0 \(the paper.s plant is damped\), got 0.5"),
    (["--beta", "-1"], "beta must be > 0, got -1.0"),
    (["--dt", "-0.2"], "dt must be > 0 s, got -0.2"),
    (["--integrator", "euler", "--dt", "2.5"], r"dt < 2/\|alpha\|"),
    (["--reward", "R7"], "unknown reward 'R7'"),
    (["--integrator", "rk9"], "unknown integrator 'rk9'"),
    (["--state", "hash"], "unknown state keying 'hash'"),
    (["--observation", "pixels"], "pixels"),
    (["--schedule", "cosine"], "unknown schedule 'cosine'"),
    (["--lr", "2"], "lr must lie in"),
    (["--gamma", "-0.1"], "gamma must lie in"),
    (["--samples", "0"], "--samples must be an integer >= 1, got 0"),
    (["--n-train", str(10**20)], rf"--n-train must be an integer <= 2\*\*63 - 1, got {10**20}"),
    (["--engine", "warp"], "unknown engine 'warp'"),
    (["--engine", "fast", "--reward", "cartpos.rewards:nosuch"],
     "module 'cartpos.rewards' has no function 'nosuch'"),
]
"""``train`` arguments (with ``--json --out OUT``) and what the message must say."""

TRAIN_ALONE = [
    (["train", "--jsonl"], "--jsonl prints one line per run of --seeds A:B"),
]

CONTROL = [
    (["--round-to", "nan"], r"--round-to: voltages must be at least two distinct finite "
                            r"values, got \(nan,\)"),
    (["--round-to", "1"], r"--round-to: .* got \(1.0,\)"),
    (["--round-to", "1,1"], r"--round-to: .* got \(1.0, 1.0\)"),
    (["--round-to="], "--round-to: bad voltage set ''"),
    (["--round-to", "step:1e-15"], r"--round-to 'step:1e-15' gives 10,000,000,000,000,000 "
                                   r"voltages; this command takes at most 100,001"),
    (["--round-to", "step:1e-6"], "gives 10,000,001 voltages; this command takes at most "
                                  "100,001"),
    (["--target", "50"], r"target must lie within the bounds \[-10.0, 20.0\], got 50.0"),
    (["--steps", "0"], "--steps must be an integer >= 1, got 0"),
    (["--steps", BIG], rf"--steps must be an integer <= 2\*\*63 - 1, got {BIG}"),
    (["--band", "-1"], "--band must be >= 0 m, got -1.0"),
    (["--band", "nan"], "--band must be finite, got nan"),
    (["--controller", "zz"], "unknown controller 'zz'"),
    (["--kp", "-1"], "kp must be"),
    (["--kp", "nan"], "kp must be"),
    (["--clip", "0"], "clip must be > 0"),
    (["--controller", "pd", "--kp", "1"], "pd needs both --kp and --kd"),
    (["--reward", "R7"], "unknown reward 'R7'"),
    (["--integrator", "rk9"], "unknown integrator 'rk9'"),
    (["--alpha", "inf"], "alpha must be finite"),
]

OPTIMAL = [
    (["--voltages", "3"], r"voltages must be at least two distinct finite values, got \(3.0,\)"),
    (["--voltages", "1,nan"], r"got \(1.0, nan\)"),
    (["--voltages", "step:1e-6"], "--voltages 'step:1e-6' gives 10,000,001 voltages; this "
                                  "command takes at most 1,001"),
    (["--target", "50"], r"target must lie within the bounds \[-10.0, 20.0\], got 50.0"),
    (["--steps", "0"], "--steps must be an integer >= 1, got 0"),
    (["--alpha", "nan"], "alpha must be finite"),
    (["--integrator", "rk9"], "unknown integrator 'rk9'"),
]

REPRODUCE = [
    (["--seeds", "0"], "--seeds must be an integer >= 1, got 0"),
    (["--seeds", BIG], rf"--seeds must be an integer <= 2\*\*63 - 1, got {BIG}"),
    (["--seeds", str(10**9)], r"reproduce --seeds 1000000000 \(9,000,000,000 training runs\) "
                              "needs about .* of memory"),
    (["--samples", "0"], "--samples must be an integer >= 1, got 0"),
    (["--integrator", "rk4"], "unknown integrator 'rk4'"),
    (["--integrator", "euler", "--integrator", "euler"], "repeats"),
    (["--integrators", "rk4"], "unknown integrator 'rk4'"),  # the old spelling
    (["--integrators", "euler", "euler"], "repeats"),
    (["--engine", "warp"], "unknown engine 'warp'"),
]
"""``reproduce`` arguments (with ``--out OUT``)."""

REPRODUCE_OUT = [
    (["--out", LONG], "has a name of 300 bytes"),
    (["--out", ""], "--out must not be empty"),
]


def refused(argv, match, capsys, folder):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (argv, err)
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err and out == ""
    assert re.search(match, err), err
    assert not list(folder.iterdir()), f"{argv} wrote {list(folder.iterdir())}"


@pytest.fixture
def empty(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("args, match", TRAIN)
def test_train(args, match, capsys, empty):
    refused(["train", "--json", "--out", str(empty / "out"), "--no-progress", *args], match,
            capsys, empty)


@pytest.mark.parametrize("args, match", TRAIN_ALONE)
def test_train_without_outputs(args, match, capsys, empty):
    refused(args, match, capsys, empty)


@pytest.mark.parametrize("args, match", CONTROL)
def test_control(args, match, capsys, empty):
    refused(["control", *args], match, capsys, empty)


@pytest.mark.parametrize("args, match", OPTIMAL)
def test_optimal(args, match, capsys, empty):
    refused(["optimal", "--no-timings", *args], match, capsys, empty)


@pytest.mark.parametrize("args, match", REPRODUCE)
def test_reproduce(args, match, capsys, empty):
    refused(["reproduce", "--out", str(empty / "out"), "--no-progress", *args], match, capsys,
            empty)


@pytest.mark.parametrize("args, match", REPRODUCE_OUT)
def test_reproduce_out(args, match, capsys, empty):
    refused(["reproduce", "--seeds", "1", "--no-progress", *args], match, capsys, empty)


@pytest.mark.parametrize("argv", [
    ["train", "--seed", "0", "--samples", "100000", "--json"],
    ["train", "--seeds", "0:10000000", "--json"],
    ["control", "--steps", "100000000"],
    ["control", "--steps", "10000000", "--json"],
])
def test_sizes_that_cannot_fit_are_refused_with_the_estimate(argv, capsys, empty, monkeypatch):
    monkeypatch.setenv("CARTPOS_MEMORY_LIMIT", "1G")
    refused(argv, r"needs about [0-9.]+ [MGT]B of memory, more than the 80% of the 1.07 GB "
                  "available", capsys, empty)


def test_an_out_that_is_a_file_or_lies_under_one(capsys, empty):
    (empty / "file").write_text("x")
    for out in ("file", "file/sub"):
        code = main(["train", "--json", "--out", out])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and "not a folder" in err
    assert (empty / "file").read_text() == "x" and len(list(empty.iterdir())) == 1


def test_an_unwritable_out_is_refused_before_work(capsys, empty):
    code = main(["train", "--json", "--out", "/proc/no/such/dir"])
    err = capsys.readouterr().err
    assert code == 2 and "--out '/proc/no/such/dir' is not writable" in err


def test_help_says_a_module_reward_runs_its_code(capsys):
    for command in ("train", "control"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "imported, which runs that module's code" in text, command

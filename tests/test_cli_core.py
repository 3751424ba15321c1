import json
import subprocess
import sys

import numpy as np
import pytest

from cartpos.cli.main import main
from conftest import TINY_ARGS, run_main


def test_train_json_keys(capsys):
    code, out, _ = run_main(capsys, "train", "--json", "--seed", "1", "--engine", "reference",
                            *TINY_ARGS)
    assert code == 0
    d = json.loads(out)
    assert {"config", "learning_curve", "greedy"} <= set(d)
    assert len(d["learning_curve"]) == 3
    assert {"positions", "voltages", "metrics"} <= set(d["greedy"])
    assert d["config"]["seed"] == 1 and d["config"]["reward"] == "sparse"
    for key in ("settle_step", "steady_start", "steady_width", "distance_to_target",
                "total_reward", "peak_acceleration", "control_effort"):
        assert key in d["greedy"]["metrics"]


def test_train_out_files_and_byte_determinism(tmp_path, capsys):
    outs = []
    for name in ("a", "b"):
        d = tmp_path / name
        code, _, _ = run_main(capsys, "train", "--out", str(d), "--reward", "quadratic", "--seed",
                              "4", "--engine", "reference", "--no-progress", *TINY_ARGS)
        assert code == 0
        outs.append(d)
    names = sorted(p.name for p in outs[0].iterdir() if not p.name.startswith("."))
    assert names == ["qtable.npz", "rounds.csv", "run.json", "trajectories.csv"]
    for n in names:
        assert (outs[0] / n).read_bytes() == (outs[1] / n).read_bytes(), n
    with np.load(outs[0] / "qtable.npz", allow_pickle=False) as z:
        assert z["q"].shape[1] == 11 and z["keys"].shape[1] == 2


def test_control_json_paper_numbers(capsys):
    code, out, _ = run_main(capsys, "control", "--controller", "p", "--kp", "0.2", "--integrator",
                            "euler", "--json")
    d = json.loads(out)
    assert code == 0 and d["metrics"]["settle_step_paper"] == 35
    assert len(d["positions"]) == 51 and len(d["voltages"]) == 50


@pytest.mark.parametrize("args,match", [
    (["train", "--json", "--reward", "R7"], "unknown reward 'R7'"),
    (["train", "--json", "--integrator", "rk9"], "unknown integrator 'rk9'"),
    (["train", "--json", "--state", "hash"], "unknown state keying 'hash'"),
    (["train", "--json", "--alpha", "nan"], "alpha must be finite"),
    (["train", "--json", "--alpha", "0.5"], "alpha must be < 0"),
    (["train", "--json", "--x-min", "30"], "x_min < x_max"),
    (["train", "--json", "--dt", "-0.2"], "dt must be > 0"),
    (["train", "--json", "--integrator", "euler", "--dt", "2.5"], r"dt < 2/\|alpha\|"),
    (["train", "--json", "--lr", "2"], "lr must lie in"),
    (["train", "--json", "--samples", "0"], "--samples must be an integer >= 1"),
    (["train", "--json", "--seed", "-3"], "--seed must be >= 0"),
    (["train", "--out", "/proc/no/such/dir"], "--out '/proc/no/such/dir' is not writable"),
    (["control", "--controller", "zz"], "unknown controller 'zz'"),
    (["control", "--kp", "-1"], "kp must be"),
])
def test_bad_input_one_line_exit_2(args, match, capsys):
    code, _out, err = run_main(capsys, *args)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    import re
    assert re.search(match, err), err


def test_argparse_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", "--alpha", "abc"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid float value: 'abc'" in err


def test_unwritable_out_leaves_no_files(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run_main(capsys, "train", "--out", str(blocker), *TINY_ARGS)
    assert code == 2 and "not a folder" in err
    assert blocker.read_text() == "x"


def test_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "cartpos.cli.main", "control", "--kp", "0.1"],
                          capture_output=True, text=True, check=True)
    assert "paper's count 23" in proc.stdout


def test_output_dir_replaces_the_set_and_keeps_user_files(tmp_path):
    from cartpos.infra.io import output_dir, write_text

    with output_dir(tmp_path) as stage:
        (stage / "extra").mkdir()
        write_text(stage / "extra" / "old.txt", "old")
    write_text(tmp_path / "extra" / "mine.txt", "user")  # the user's, inside our folder
    write_text(tmp_path / "keep.txt", "kept")
    with output_dir(tmp_path, owned=("extra",)) as stage:
        write_text(stage / "a.txt", "new")
    assert (tmp_path / "a.txt").read_text() == "new"
    assert not (tmp_path / "extra" / "old.txt").exists()  # the old set's file is gone
    assert (tmp_path / "extra" / "mine.txt").read_text() == "user"  # the user's is kept
    assert (tmp_path / "keep.txt").read_text() == "kept"
    with pytest.raises(RuntimeError), output_dir(tmp_path) as stage:
        write_text(stage / "a.txt", "half")
        raise RuntimeError("boom")
    assert (tmp_path / "a.txt").read_text() == "new"
    assert sorted(p.name for p in (tmp_path / ".cartpos").iterdir())[0] == "current"
    assert len(list((tmp_path / ".cartpos").iterdir())) == 2  # current and its version

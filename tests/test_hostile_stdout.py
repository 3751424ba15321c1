"""Hostile user code and stdout: ``--json`` stays parseable, outputs stay put, exits reported.

A user reward module may write to file descriptor 1 directly (``os.write(1, ...)``,
``sys.__stdout__``), at import or at every call; a command with ``--json`` / ``--jsonl``
still prints one parseable document (the writes go to stderr). A module that changes the
working folder cannot move a relative ``--out``; one that calls ``os._exit`` or ``sys.exit``
is reported in one line (exit 2), never a silent exit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cartpos.cli.main import main
from hostile import refused

SRC = Path(__file__).resolve().parents[1] / "src"

TRAIN = ["train", "--samples", "2", "--rounds", "2", "--steps", "4", "--no-progress"]

NOISY = """\
import os, sys
os.write(1, b"fd1 at import\\n")
sys.__stdout__.write("dunder stdout at import\\n")
sys.__stdout__.flush()
print("print at import")

def reward(x_next, r):
    os.write(1, b"fd1 at call\\n")
    print("print at call")
    return -abs(x_next - r)
"""

STUDY = """\
name = "noisy"
seeds = "0:2"
[base]
samples = 2
rounds = 2
steps = 4
[[arm]]
name = "mine"
reward = "{reward}"
"""


def _env(folder: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), str(folder), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env


def _cartpos(folder: Path, *argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cartpos_entry", *argv], cwd=folder,
                          env=_env(folder), capture_output=True, text=True, timeout=600)


COMMANDS = {
    "train-json-reference": ([*TRAIN, "--engine", "reference", "--json"], "json"),
    "train-json-auto": ([*TRAIN, "--json"], "json"),
    "train-seeds-json": ([*TRAIN, "--engine", "reference", "--seeds", "0:3", "--json"],
                         "json"),
    "train-seeds-jsonl": ([*TRAIN, "--engine", "reference", "--seeds", "0:3", "--jsonl"],
                          "jsonl"),
    "study-status-json": (["study", "status", "noisy.toml", "--json"], "json"),
}


SLOW_COMMANDS = ("train-json-auto", "train-seeds-json", "train-seeds-jsonl", "study-status-json")
"""Over a CPU-second each (DEVELOPERS.md, the quick loop): the full suite runs them."""


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW_COMMANDS
                                  else c for c in COMMANDS])
def test_writes_to_fd1_leave_the_json_parseable(case, tmp_path):
    (tmp_path / "noisy_mod.py").write_text(NOISY)
    (tmp_path / "noisy.toml").write_text(STUDY.format(reward="noisy_mod:reward"))
    argv, kind = COMMANDS[case]
    if argv[0] == "train":
        argv = [*argv, "--reward", "noisy_mod:reward"]
    res = _cartpos(tmp_path, *argv)
    assert res.returncode == 0, res.stderr[-2000:]
    if kind == "json":
        assert json.loads(res.stdout)
    else:
        lines = res.stdout.splitlines()
        assert len(lines) == 3 and all(json.loads(ln)["seed"] == s
                                       for s, ln in enumerate(lines))
    assert "at import" not in res.stdout and "at call" not in res.stdout
    assert "fd1 at import" in res.stderr and "dunder stdout at import" in res.stderr
    if argv[0] == "train":
        assert "fd1 at call" in res.stderr and "print at call" in res.stderr


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_without_json_the_results_stay_on_stdout(tmp_path):
    (tmp_path / "noisy_mod.py").write_text(NOISY)
    res = _cartpos(tmp_path, *TRAIN, "--engine", "reference", "--reward", "noisy_mod:reward",
                   "--out", "o")
    assert res.returncode == 0 and res.stdout.startswith("trained "), res


def _module(folder: Path, name: str, source: str) -> str:
    import importlib

    (folder / f"{name}.py").write_text(source)
    sys.modules.pop(name, None)
    importlib.invalidate_caches()
    return name


CHDIRS = {
    "at-import": "import os\nos.chdir('/')\ndef reward(x_next, r):\n    return -abs(x_next - r)\n",
    "at-call": "import os\ndef reward(x_next, r):\n    os.chdir('/')\n"
               "    return -abs(x_next - r)\n",
    "fchdir": "import os\nfd = os.open('/', os.O_RDONLY)\ndef reward(x_next, r):\n"
              "    os.fchdir(fd)\n    return -abs(x_next - r)\n",
    "imported-chdir": "from os import chdir\nchdir('/tmp')\ndef reward(x_next, r):\n"
                      "    chdir('/')\n    return -abs(x_next - r)\n",
}


@pytest.mark.parametrize("case", CHDIRS)
@pytest.mark.parametrize("seeds", [[], ["--seeds", "0:2"]])
def test_a_chdir_in_user_code_cannot_move_the_outputs(case, seeds, capsys, folder):
    name = _module(folder, f"chdir_{case.replace('-', '_')}_{len(seeds)}", CHDIRS[case])
    assert main([*TRAIN, "--engine", "reference", "--reward", f"{name}:reward", *seeds,
                 "--out", "rel"]) == 0
    err = capsys.readouterr().err
    assert os.getcwd() == str(folder)
    assert (folder / "rel" / ("runs.json" if seeds else "run.json")).is_file()
    assert not os.path.lexists("/rel") and not os.path.lexists("/tmp/rel")
    assert f"reward '{name}:reward' changed the working folder" in err


EXITS = {
    "os-exit-at-import": ("import os\nos._exit(7)\n", r"importing module .* failed: "
                          r"ExitCalled: called os._exit\(7\).*\(.*:2\)"),
    "os-exit-at-call": ("import os\ndef reward(x_next, r):\n    os._exit(7)\n",
                        r"raised ExitCalled: called os._exit\(7\).*\(.*:3\) at x="),
    "from-os-exit": ("from os import _exit\ndef reward(x_next, r):\n    _exit(0)\n",
                     r"raised ExitCalled: called os._exit\(0\)"),
    "sys-exit-at-call": ("import sys\ndef reward(x_next, r):\n    sys.exit(0)\n",
                         r"raised SystemExit: 0"),
}


@pytest.mark.parametrize("command", ["train", "study-run"])
@pytest.mark.parametrize("case", EXITS)
def test_user_code_that_exits_the_process_is_reported(case, command, capsys, folder):
    source, match = EXITS[case]
    name = _module(folder, "exits_" + case.replace("-", "_"), source)
    if command == "train":
        argv = [*TRAIN, "--engine", "reference", "--reward", f"{name}:reward", "--json"]
    else:
        (folder / "e.toml").write_text(STUDY.format(reward=f"{name}:reward"))
        argv = ["study", "run", "e.toml", "--no-progress", "--engine", "reference"]
    refused(argv, rf"reward '{name}:reward'.*{match}", capsys, folder)
    assert os._exit.__module__ in ("posix", "nt")  # the real one is back

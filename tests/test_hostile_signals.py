"""Hostile signals: a Ctrl-C or SIGTERM at any moment gives 130 / 143 and one line, never 0.

The subprocess cases start the ``cartpos`` entry (:mod:`cartpos_entry`) the way the console
script does and signal it at a random moment of its first 2.5 s: during the heavy imports,
the parsing, or the training. The clock starts once the child's interpreter has started (it
writes one byte then): a signal during Python's own start-up, before any cartpos code runs,
is Python's (see :mod:`cartpos_entry`). The in-process cases check that a signal a library
swallows, or turns into another error, still ends the command with its code and one line.
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cartpos.cli import main as cli_main
from cartpos.errors import ConfigError

SRC = Path(__file__).resolve().parents[1] / "src"

LONG = ["train", "--seed", "0", "--samples", "3000", "--engine", "reference", "--no-progress",
        "--json"]
"""A command of many seconds (its imports included), so every signal lands before its end."""

CHILD = ("import os, sys\n"
         "import cartpos_entry\n"
         "cartpos_entry.install_exit_now()\n"
         "os.write(1, b'R')\n"
         "sys.exit(cartpos_entry.main(sys.argv[1:]))\n")
"""The console script's steps, plus one byte on stdout once the interpreter has started."""

N_DELAYS = 16
DELAYS = ((np.arange(N_DELAYS) + np.random.default_rng(32).uniform(0.0, 1.0, N_DELAYS))
          * (2.5 / N_DELAYS)).round(3).tolist()
"""16 random moments (s) in the first 2.5 s of the command, one in each of its sixteen
0.156 s windows (stratified: every window of imports, parsing and training is hit, which the
40 uniform draws of before did not promise, at 40 % of their cost)."""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env


def _signal_at(delay: float, sig: int, tmp_path: Path,
               argv: list[str] = LONG) -> tuple[int, str, bytes]:
    proc = subprocess.Popen([sys.executable, "-c", CHILD, *argv], cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stdout.read(1) == b"R"
        time.sleep(delay)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err.decode(), out


@pytest.mark.slow
@pytest.mark.parametrize("delay", DELAYS)
def test_a_random_sigint_in_the_first_seconds_is_one_line_and_130(delay, tmp_path):
    code, err, out = _signal_at(delay, signal.SIGINT, tmp_path)
    assert (code, err) == (130, "cartpos: interrupted\n"), (delay, code, err[-600:])
    assert out == b""  # the run never printed a record it did not finish
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("delay", DELAYS[::2])
def test_a_random_sigterm_in_the_first_seconds_is_one_line_and_143(delay, tmp_path):
    code, err, _ = _signal_at(delay, signal.SIGTERM, tmp_path)
    assert (code, err) == (143, "cartpos: terminated\n"), (delay, code, err[-600:])


EARLY = np.random.default_rng(33).uniform(0.0, 0.5, 4).round(3).tolist()
"""Moments inside a study command's imports, as shares of the whole command's time (the
readers, ``status`` and ``export``, take well under a second: they never load numba)."""


def _study_argv(command: str) -> list[str]:
    return ["study", command, "tiny.toml", *(["--format", "csv"] if command == "export" else [])]


@functools.cache
def _unsignalled_seconds(command: str) -> float:
    """Seconds from the child's first byte to its end, for ``command`` left alone."""
    import tempfile

    from hostile import TINY_TOML

    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "tiny.toml").write_text(TINY_TOML)
        proc = subprocess.Popen([sys.executable, "-c", CHILD, *_study_argv(command)], cwd=d,
                                env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        assert proc.stdout.read(1) == b"R"
        t0 = time.monotonic()
        proc.communicate(timeout=120)
        assert proc.returncode >= 0, (command, proc.returncode)  # export: 2, no store yet
        return time.monotonic() - t0


@pytest.mark.slow
@pytest.mark.parametrize("share", EARLY)
@pytest.mark.parametrize("command", ["export", "status", "run"])
def test_a_sigint_while_a_study_command_imports(command, share, tmp_path):
    from hostile import TINY_TOML

    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    delay = share * min(_unsignalled_seconds(command), 0.6)
    code, err, out = _signal_at(delay, signal.SIGINT, tmp_path, _study_argv(command))
    assert (code, err, out) == (130, "cartpos: interrupted\n", b""), (delay, code, err[-600:])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]


def _command(monkeypatch, func) -> None:
    """Make ``cartpos control`` run ``func(args)`` instead (the parser is the real one)."""
    real = cli_main.build_parser

    def build():
        parser = real()
        parser.set_defaults(func=func)
        for action in parser._subparsers._group_actions:
            for sub in action.choices.values():
                sub.set_defaults(func=func)
        return parser

    monkeypatch.setattr(cli_main, "build_parser", build)


def _swallows(args) -> int:
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    except KeyboardInterrupt:  # a library's bare except: the interrupt is lost here
        pass
    return 0


def _converts(args) -> int:
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1)
    except KeyboardInterrupt as exc:  # a library that turns it into an error of its own
        raise ConfigError("something else went wrong") from exc
    return 0


@pytest.mark.parametrize("func, code, word", [(_swallows, 130, "interrupted"),
                                              (_converts, 143, "terminated")])
def test_a_signal_a_library_swallows_still_ends_the_command(func, code, word, capsys,
                                                            monkeypatch):
    _command(monkeypatch, func)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert cli_main.main(["control"]) == code
    assert capsys.readouterr() == ("", f"cartpos: {word}\n")
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_the_entry_imports_nothing_heavy_before_its_handlers():
    """``cartpos_entry`` loads no cartpos, numpy or numba module of its own."""
    code = ("import sys\nimport cartpos_entry\n"
            "heavy = [m for m in sys.modules if m.split('.')[0] in "
            "('cartpos', 'numpy', 'numba', 'gymnasium', 'pandas')]\n"
            "print(heavy)\n")
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "[]"

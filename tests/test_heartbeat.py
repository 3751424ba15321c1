"""Waits that speak: heartbeats, timestamped lines off a terminal, a bounded time left."""

from __future__ import annotations

import io
import re
import time
from types import SimpleNamespace

import pytest

from cartpos.infra import heartbeat
from cartpos.infra.heartbeat import Heartbeat, notice, seconds_words
from cartpos.learn.engine import compile as engine_compile
from cartpos.report.progress import StageBar

STAMP = r"\d\d:\d\d:\d\d "


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def fast(monkeypatch):
    """Heartbeats every 50 ms, from the start."""
    monkeypatch.setattr(heartbeat, "LINE_EVERY_S", 0.05)
    monkeypatch.setattr(heartbeat, "TTY_EVERY_S", 0.05)
    monkeypatch.setattr(heartbeat, "QUIET_S", 0.0)


def test_off_a_terminal_a_wait_writes_timestamped_lines(fast):
    out = io.StringIO()
    with Heartbeat("cartpos: compiling", stream=out, estimate_s=40.0):
        time.sleep(0.3)
    lines = out.getvalue().splitlines()
    assert len(lines) >= 3
    for ln in lines:
        assert re.fullmatch(STAMP + r"cartpos: compiling: \d+ s so far \(expected about 40 s\)",
                            ln), ln


def test_on_a_terminal_a_spinner_counts_and_clears_its_line(fast):
    out = Tty()
    with Heartbeat("cartpos: compiling", stream=out):
        time.sleep(0.3)
    text = out.getvalue()
    assert "\n" not in text and text.count("\r") >= 3 and text.endswith("\r\033[K")
    assert re.search(r"\r[|/\\-] cartpos: compiling: 0 s so far", text)


def test_a_short_step_says_nothing():
    out = io.StringIO()
    with Heartbeat("quick", stream=out):  # the default: silent for 2 s
        time.sleep(0.05)
    assert out.getvalue() == ""


def test_notices_are_stamped_only_off_a_terminal():
    plain, tty = io.StringIO(), Tty()
    notice("cartpos: hello", plain)
    notice("cartpos: hello", tty)
    assert re.fullmatch(STAMP + "cartpos: hello\n", plain.getvalue())
    assert tty.getvalue() == "cartpos: hello\n"
    assert [seconds_words(s) for s in (4.4, 65, 7300)] == ["4 s", "1 min 5 s", "2 h 1 min"]


def test_the_time_left_never_exceeds_twice_the_remaining_measured_time():
    now = [0.0]
    bar = StageBar({"claims": 0.5, "figures": 19.4, "report": 1.0}, "t", disable=True,
                   clock=lambda: now[0])
    assert bar.eta_s() == pytest.approx(20.9)  # nothing done: the measured costs
    with bar.stage("claims"):
        now[0] += 13.0  # a stage 26 times slower than measured (a loaded rerun)
    # tqdm's rate would say 26 x 20.4 s = 9 min; the bound says at most 2 x 20.4 s
    assert bar.eta_s() == pytest.approx(2 * 20.4)
    with bar.stage("figures"):
        bar.part(0.5)
        now[0] += 2.0
        assert bar.eta_s() <= 2 * (0.5 * 19.4 + 1.0)
    fast_bar = StageBar({"a": 10.0, "b": 10.0}, "t", disable=True, clock=lambda: now[0])
    with fast_bar.stage("a"):
        now[0] += 5.0  # twice as fast as measured
    assert fast_bar.eta_s() == pytest.approx(5.0)


def test_stage_lines_off_a_terminal(fast, capsys):
    bar = StageBar({"statistics": 2.0, "figures": 1.0}, "cartpos study report", lines=True)
    with bar.stage("statistics"):
        bar.part(0.5, "bootstrap")
        time.sleep(0.3)
    with bar.stage("figures"):
        pass
    bar.close()
    lines = capsys.readouterr().err.splitlines()
    assert all(re.match(STAMP + "cartpos study report: ", ln) for ln in lines), lines
    beats = [ln for ln in lines if "so far" in ln]
    assert beats and all(re.search(r"statistics: bootstrap, \d+ s so far, about \d+ s left", b)
                         for b in beats[:1])
    assert "cartpos study report: done in" in lines[-1]


def test_off_a_terminal_a_failing_stage_leaves_only_its_error(capsys):
    bar = StageBar({"loading runs": 1.0}, "cartpos study report", lines=True)
    with pytest.raises(RuntimeError, match="bad row"):
        try:
            with bar.stage("loading runs"):
                raise RuntimeError("bad row")
        finally:
            bar.close()
    assert capsys.readouterr().err == ""  # the command's one-line error comes next


class _SlowDispatcher:
    """A stand-in kernel whose compile takes 0.3 s and counts as a cache miss."""

    def __init__(self) -> None:
        self.stats = SimpleNamespace(cache_misses={})  # what numba's dispatchers count

    def compile(self, sig) -> None:
        time.sleep(0.3)
        self.stats.cache_misses = {sig: 1}


def test_the_compile_names_what_it_compiles_why_and_beats(fast, monkeypatch, capsys, tmp_path):
    slow = _SlowDispatcher()
    monkeypatch.setattr(engine_compile, "kernel_signatures", lambda *w: [(slow, ("f8",))])
    monkeypatch.setattr(engine_compile, "_is_cached", lambda d, s: False)
    monkeypatch.setattr(engine_compile, "_READY", set())
    monkeypatch.setattr(engine_compile, "_CHECKED", True)
    monkeypatch.setattr(engine_compile, "_WHY", "first use of this specialisation")
    monkeypatch.setattr(engine_compile, "_times_path", lambda: tmp_path / "compile_s.json")
    monkeypatch.setattr(engine_compile, "_load_factor", lambda: (2.0, 3.0, 2))
    monkeypatch.setattr(engine_compile, "COMPILE_CPU_S", {"default": 8, "expression": 7})
    monkeypatch.setattr(engine_compile, "COMPILE_CPU_S_LOADED",  # measured at a higher load
                        {"default": 14, "expression": 12, "load": 9.0})
    engine_compile.ensure_compiled(programs=True)
    err = capsys.readouterr().err.splitlines()
    names = ("the default engine", "the engine's specialisation for reward expressions")
    assert re.fullmatch(STAMP + rf"cartpos: compiling {names[0]}, {names[1]} \(first use of "
                        r"this specialisation; about 30 s of wall time here, from 7 CPU-s at "
                        r"load 3.0 on 2 cores; 8 CPU-s at load 3.0 on 2 cores\) \.\.\.", err[0])
    assert "after an install" not in err[0]
    assert any(re.fullmatch(STAMP + r"cartpos: compiling: 0 s so far \(expected about 30 s\)",
                            ln) for ln in err[1:-1])
    assert re.fullmatch(STAMP + rf"cartpos: compiled {names[0]}, {names[1]} in 0\.\d s .*",
                        err[-1])
    # the next estimate is this machine's measurement, scaled by the load factor
    monkeypatch.setattr(engine_compile, "_load_factor", lambda: (4.0, 7.0, 2))
    est, basis = engine_compile.compile_estimate([names[0]])
    assert 0.5 < est < 1.5 and basis == "the last compile here, scaled by the load"
    monkeypatch.setattr(engine_compile, "_READY", set())
    engine_compile.ensure_compiled(programs=True)  # the second time: the same notice, once
    assert capsys.readouterr().err.count("cartpos: compiling the default engine") == 1


def test_specialisations_are_named():
    name = engine_compile.specialisation_name
    assert name(False, False, False) == "the default engine"
    assert name(False, True, True) == ("the engine's specialisation for built-in and function "
                                       "rewards with shaping and variant switches")


def test_the_start_up_heartbeat_ends_when_anything_speaks(fast, capsys):
    with heartbeat.starting("cartpos x: starting"):
        time.sleep(0.3)
        notice("cartpos: compiling the default engine ...")
        time.sleep(0.3)  # the start-up heartbeat is over: no more of its lines
    lines = capsys.readouterr().err.splitlines()
    first = lines.index(next(ln for ln in lines if "compiling" in ln))
    assert first >= 2 and all("cartpos x: starting: " in ln for ln in lines[:first])
    assert lines[first + 1:] == []


def test_training_progress_off_a_terminal_is_timestamped_lines(fast, capsys):
    from cartpos.study.runner import Progress

    class Chunk(list):
        work = 50

    bar = Progress(4, 100, True)
    time.sleep(0.2)
    bar.update(Chunk([1, 2]))
    time.sleep(0.2)
    bar.update(Chunk([3, 4]))
    bar.close()
    lines = capsys.readouterr().err.splitlines()
    assert "\r" not in "".join(lines) and len(lines) >= 3
    assert all(re.match(STAMP + r"training: +\d+% \(\d/4 runs\)", ln) for ln in lines), lines
    assert any(re.search(r" 50% \(2/4 runs\), 0 s so far, about 0 s left$", ln) for ln in lines)
    assert re.fullmatch(STAMP + r"training: 100% \(4/4 runs\) in 0 s", lines[-1])


def test_a_bar_needs_a_terminal_with_a_width():
    import os
    import pty

    from cartpos.infra.heartbeat import bar_fits

    assert not bar_fits(io.StringIO()) and not bar_fits(Tty())  # no terminal behind it
    parent, child = pty.openpty()
    try:
        with os.fdopen(os.dup(child), "w") as tty:
            assert tty.isatty() and os.get_terminal_size(child).columns == 0
            assert not bar_fits(tty)  # a pseudo-terminal of 0 columns: tqdm draws nothing
            import fcntl
            import struct
            import termios

            fcntl.ioctl(child, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
            assert bar_fits(tty)
    finally:
        os.close(parent)
        os.close(child)


def test_the_start_up_quiet_time_counts_from_the_process_start(monkeypatch, capsys):
    """A process 5 s old when the start-up heartbeat begins speaks at once, saying 5 s."""
    from cartpos.infra import wallclock

    monkeypatch.setattr(wallclock, "process_start_age", lambda: 5.0)
    with heartbeat.starting("cartpos x: starting"):
        time.sleep(0.3)  # QUIET_S is 2 s: without the process's age this would be silent
    lines = capsys.readouterr().err.splitlines()
    assert lines and re.fullmatch(STAMP + r"cartpos x: starting: 5 s so far", lines[0])


def test_a_new_speaker_is_due_within_a_line_interval_of_the_last_line(monkeypatch):
    """Quiet time never stretches a log's silence past LINE_EVERY_S after the last line."""
    monkeypatch.setattr(heartbeat, "_LAST_LINE", [])
    now = time.monotonic()
    assert heartbeat.quiet_left(2.0, now) == pytest.approx(2.0, abs=0.05)  # no line yet
    monkeypatch.setattr(heartbeat, "LINE_EVERY_S", 4.0)
    monkeypatch.setattr(heartbeat, "_LAST_LINE", [now - 3.5])  # a line 3.5 s ago
    assert heartbeat.quiet_left(2.0, now) == pytest.approx(0.5, abs=0.05)
    monkeypatch.setattr(heartbeat, "_LAST_LINE", [now - 9.0])
    assert heartbeat.quiet_left(2.0, now) == 0.0
    out = io.StringIO()
    notice("a line", stream=out)  # off a terminal: recorded
    assert heartbeat._LAST_LINE[0] >= now

"""Waits that speak: a heartbeat beside any step that may take more than a couple of seconds.

A step that makes no progress of its own for a while (numba compiling a kernel, a report's
statistics) runs inside :class:`Heartbeat`, a thread that shows it is alive: on a terminal a
spinner with the elapsed seconds, rewritten in place every :data:`TTY_EVERY_S`; on anything
else (a CI log, a pipe) a plain line with a timestamp every :data:`LINE_EVERY_S`, so the log
says when each wait began and how long it lasted. A step shorter than :data:`QUIET_S` shows
nothing. :func:`notice` writes a one-line notice the same way (timestamped off a terminal).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

QUIET_S = 2.0
"""A step shorter than this (s) shows no heartbeat."""

TTY_EVERY_S = 0.5
"""The spinner's refresh interval on a terminal (s)."""

LINE_EVERY_S = 3.0
"""Interval (s) between the timestamped lines written when the stream is not a terminal.

Below 5 s with a margin: on a loaded machine a thread wakes a second or more late, and a
log must show no silence longer than 5 s."""

SPINNER = "|/-\\"
"""The spinner's frames."""


def is_terminal(stream: TextIO | None = None) -> bool:
    """Whether ``stream`` (default stderr) is a terminal (else: plain timestamped lines)."""
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed, or not a real file
        return False


def bar_fits(stream: TextIO | None = None) -> bool:
    """Whether a progress bar can be drawn on ``stream`` (stderr): a terminal with a width.

    A pseudo-terminal that reports 0 columns (some harnesses) makes tqdm draw nothing, so
    the plain timestamped lines are used there as off a terminal.
    """
    stream = sys.stderr if stream is None else stream
    if not is_terminal(stream):
        return False
    try:
        return os.get_terminal_size(stream.fileno()).columns > 0
    except (AttributeError, ValueError, OSError):
        return False


def stamp() -> str:
    """The wall-clock time as ``HH:MM:SS``, the prefix of a plain line."""
    return time.strftime("%H:%M:%S")


_STARTUP: Heartbeat | None = None
"""The start-up heartbeat (:func:`starting`) while it runs."""

_LAST_LINE: list[float] = []
"""``time.monotonic()`` of the last line written off a terminal (empty: none yet)."""


def wrote_line() -> None:
    """Record that a line was written now (off a terminal): the quiet time counts from it."""
    _LAST_LINE[:] = [time.monotonic()]


def quiet_left(quiet_s: float, since: float) -> float:
    """Seconds until the next line is due, for a speaker that started at ``since``.

    ``quiet_s`` after ``since``, but never later than :data:`LINE_EVERY_S` after the last
    line anyone wrote (:func:`wrote_line`): so a new heartbeat or bar that starts just before
    the old one would have spoken leaves no gap longer than that in a log.
    """
    now = time.monotonic()
    due = since + quiet_s
    if _LAST_LINE:
        due = min(due, _LAST_LINE[0] + LINE_EVERY_S)
    return max(due - now, 0.0)


def spoke() -> None:
    """Something else speaks now: end the start-up heartbeat first (its line cleared)."""
    global _STARTUP
    hb, _STARTUP = _STARTUP, None
    if hb is not None:
        hb.stop()


@contextmanager
def starting(what: str, enabled: bool = True) -> Iterator[Heartbeat]:
    """A heartbeat for a command's start (imports, checks) that ends when anything speaks.

    The first :func:`notice`, :class:`Heartbeat` or progress bar (each calls :func:`spoke`)
    ends it, so it never interleaves with their lines. Its quiet time and elapsed seconds
    count from the process's start (:func:`cartpos.infra.wallclock.process_start_age`): the
    interpreter's start and the imports before this call are part of the wait.
    """
    global _STARTUP
    from cartpos.infra.wallclock import process_start_age

    hb = Heartbeat(what, enabled=enabled, started_s_ago=process_start_age() or 0.0)
    with hb:
        _STARTUP = hb
        try:
            yield hb
        finally:
            _STARTUP = None


def notice(text: str, stream: TextIO | None = None) -> None:
    """Write ``text`` as one line on ``stream`` (stderr), timestamped when not a terminal."""
    spoke()
    stream = sys.stderr if stream is None else stream
    tty = is_terminal(stream)
    stream.write((text if tty else f"{stamp()} {text}") + "\n")
    stream.flush()
    if not tty:
        wrote_line()


def seconds_words(s: float) -> str:
    """``"8 s"``, ``"2 min 5 s"``: a duration for a person."""
    s = max(0.0, float(s))
    if s < 60:
        return f"{s:.0f} s"
    m, sec = divmod(round(s), 60)
    return f"{m} min {sec} s" if m < 60 else f"{m // 60} h {m % 60} min"


class Heartbeat:
    """A thread that, while the ``with`` block runs, shows that ``what`` is still going on.

    Parameters
    ----------
    what : str
        What is waited for, in words (``"cartpos: compiling the engine"``).
    stream : file, optional
        Where to write (stderr).
    quiet_s : float, optional
        Nothing is written before this many seconds (s; default :data:`QUIET_S`).
    estimate_s : float, optional
        The expected duration (s), shown beside the elapsed time.
    enabled : bool
        ``False``: the block runs with no thread.
    started_s_ago : float
        The wait began this many seconds before the block (s): its elapsed time and quiet
        time count from then (the start-up heartbeat: from the process's start).

    Examples
    --------
    >>> import io
    >>> with Heartbeat("nap", stream=io.StringIO(), quiet_s=0.0) as hb:
    ...     pass
    >>> hb.elapsed_s >= 0.0
    True
    """

    def __init__(self, what: str, *, stream: TextIO | None = None,
                 quiet_s: float | None = None, estimate_s: float | None = None,
                 enabled: bool = True, started_s_ago: float = 0.0) -> None:
        self.what = what
        self.stream = sys.stderr if stream is None else stream
        self.quiet_s = QUIET_S if quiet_s is None else float(quiet_s)
        self.estimate_s = estimate_s
        self.enabled = enabled
        self.started_s_ago = max(float(started_s_ago), 0.0)
        self.beats = 0
        self.elapsed_s = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0

    def text(self, elapsed: float) -> str:
        """The heartbeat's words after ``elapsed`` seconds."""
        est = ("" if self.estimate_s is None else
               f" (expected about {seconds_words(self.estimate_s)})")
        return f"{self.what}: {seconds_words(elapsed)} so far{est}"

    def _run(self) -> None:
        tty = is_terminal(self.stream)
        quiet = (max(self._t0 + self.quiet_s - time.monotonic(), 0.0) if tty
                 else quiet_left(self.quiet_s, self._t0))
        if self._stop.wait(quiet):
            return
        try:
            while True:
                el = time.monotonic() - self._t0
                if tty:
                    self.stream.write(f"\r{SPINNER[self.beats % len(SPINNER)]} "
                                      f"{self.text(el)}\033[K")
                else:
                    self.stream.write(f"{stamp()} {self.text(el)}\n")
                self.stream.flush()
                if not tty:
                    wrote_line()
                self.beats += 1
                if self._stop.wait(TTY_EVERY_S if tty else LINE_EVERY_S):
                    break
            if tty:
                self.stream.write("\r\033[K")  # leave the line to what comes next
                self.stream.flush()
        except (OSError, ValueError):  # the stream went away: stay silent
            return

    def __enter__(self) -> Heartbeat:
        self._t0 = time.monotonic() - self.started_s_ago
        if self.enabled:
            spoke()
            self._thread = threading.Thread(target=self._run, name="cartpos-heartbeat",
                                            daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """End the heartbeat (its spinner line cleared); the block may go on."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()

    def __exit__(self, *exc) -> None:
        self.stop()
        self.elapsed_s = time.monotonic() - self._t0


__all__ = ["LINE_EVERY_S", "QUIET_S", "TTY_EVERY_S", "Heartbeat", "bar_fits", "is_terminal",
           "notice", "quiet_left", "seconds_words", "spoke", "stamp", "starting", "wrote_line"]

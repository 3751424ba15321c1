"""The command's wall time: what a user waited, interpreter start-up and imports included.

A command's "wall time" in its output is the time since its process started when the command
is the process (``cartpos ...`` on a shell), not since its work began: the imports, the
engine's load or compile and the store are part of the wait. :func:`start_command` marks the
start (the entry point calls it); :func:`command_wall_s` reads the time since.
"""

from __future__ import annotations

import os
import time

_STARTED: float | None = None
"""``time.monotonic()`` at the command's start (its process's start when it is the process)."""


def process_start_age() -> float | None:
    """Seconds since this process started, from ``/proc`` (Linux); ``None`` elsewhere."""
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        with open("/proc/uptime", encoding="ascii") as f:
            uptime = float(f.read().split()[0])
        started = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22: starttime, ticks
    except (OSError, ValueError, IndexError):
        return None
    return max(uptime - started, 0.0)


def start_command(whole_process: bool) -> None:
    """Mark a command's start: now, or (``whole_process``) when this process started."""
    global _STARTED
    age = process_start_age() if whole_process else None
    _STARTED = time.monotonic() - (age or 0.0)


def command_wall_s() -> float | None:
    """Wall time since :func:`start_command`, s (``None`` if no command was started)."""
    return None if _STARTED is None else time.monotonic() - _STARTED


def wall_s(t0: float) -> float:
    """The command's wall time so far, s.

    Since :func:`start_command` when a command was started, else since ``t0`` (a
    ``time.perf_counter()`` value: a library call's own start).
    """
    wall = command_wall_s()
    return time.perf_counter() - t0 if wall is None else wall


__all__ = ["command_wall_s", "process_start_age", "start_command", "wall_s"]

"""The process's wall time: what a user waited, interpreter start-up and imports included.

A command's "wall time" in its output is the time since its process started, not since its
work began: the imports, the engine's load or compile and the store are part of the wait.
"""

from __future__ import annotations

import os
import time

_IMPORTED = time.monotonic()
"""When this module was first imported (the fallback start where ``/proc`` is missing)."""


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


def process_wall_s() -> float:
    """Wall time of this process so far, in s (since ``cartpos`` was imported if unknown)."""
    age = process_start_age()
    return time.monotonic() - _IMPORTED if age is None else age


__all__ = ["process_start_age", "process_wall_s"]

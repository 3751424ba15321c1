"""Run a command and report the longest stretch without output: on a terminal and piped.

Run ``python benchmarks/capture_gaps.py [--mode pty|pipe|both] [--over 5] [--log PREFIX]
[--empty-numba-cache] -- COMMAND ...``. ``pty`` runs the command on a pseudo-terminal of 120
columns (stdin, stdout and stderr on it, as in a user's shell: a progress bar redraws its line
with carriage returns); ``pipe`` with stdout and stderr piped (as in a CI log). Every line or
redrawn line is timestamped as it arrives (seconds since the start); the gaps are measured
between consecutive pieces of output, from the start to the first one and from the last one
to the exit. Prints the largest gap and every gap longer than ``--over`` seconds with the
output around it, and exits 1 if there is one (2 if the command failed). ``--log PREFIX``
writes each capture to ``PREFIX.<mode>.log``; ``--empty-numba-cache`` points
``NUMBA_CACHE_DIR`` at a new empty folder for each run (what a fresh install pays).
"""

from __future__ import annotations

import argparse
import fcntl
import os
import pty
import re
import selectors
import struct
import subprocess
import sys
import tempfile
import termios
import time

COLUMNS = 120
"""Width of the pseudo-terminal (a progress bar is drawn only on a terminal with a width)."""

_PIECE = re.compile(rb"[^\r\n]+")


def _pieces(buffer: bytes) -> tuple[list[bytes], bytes]:
    """Complete pieces of output (ended by CR or LF) and the unfinished rest."""
    cut = max(buffer.rfind(b"\n"), buffer.rfind(b"\r"))
    if cut < 0:
        return [], buffer
    return _PIECE.findall(buffer[:cut + 1]), buffer[cut + 1:]


def capture(command: list[str], mode: str, env: dict[str, str]) -> tuple[list, float, int]:
    """Run ``command``; return ``[(t, text), ...]``, the total seconds and the exit code."""
    sel = selectors.DefaultSelector()
    t0 = time.perf_counter()
    if mode == "pty":
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, COLUMNS, 0, 0))
        env = {**env, "COLUMNS": str(COLUMNS)}
        proc = subprocess.Popen(command, stdin=slave, stdout=slave, stderr=slave, env=env,
                                start_new_session=True)
        os.close(slave)
        sel.register(master, selectors.EVENT_READ)
        fds = [master]
    else:
        proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, env=env)
        fds = [proc.stdout.fileno(), proc.stderr.fileno()]
        for fd in fds:
            sel.register(fd, selectors.EVENT_READ)
    events: list[tuple[float, str]] = []
    rest = {fd: b"" for fd in fds}
    open_fds = set(fds)
    while open_fds:
        for key, _ in sel.select(timeout=1.0):
            fd = key.fd
            try:
                data = os.read(fd, 65536)
            except OSError:  # a pty's master reads EIO once the child side is closed
                data = b""
            now = time.perf_counter() - t0
            if not data:
                sel.unregister(fd)
                open_fds.discard(fd)
                if rest[fd].strip():
                    events.append((now, rest[fd].decode(errors="replace")))
                continue
            done, rest[fd] = _pieces(rest[fd] + data)
            events += [(now, p.decode(errors="replace")) for p in done if p.strip()]
    code = proc.wait()
    total = time.perf_counter() - t0
    if mode == "pty":
        os.close(master)
    return events, total, code


def gaps(events: list, total: float) -> list[tuple[float, float, str, str]]:
    """``(start, seconds, before, after)`` of every stretch without output, longest first."""
    out = []
    last_t, last_text = 0.0, "(start)"
    for t, text in [*events, (total, "(exit)")]:
        out.append((last_t, t - last_t, last_text, text))
        last_t, last_text = t, text
    return sorted(out, key=lambda g: -g[1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("pty", "pipe", "both"), default="both")
    ap.add_argument("--over", type=float, default=5.0, help="report gaps longer than this (s)")
    ap.add_argument("--log", default=None, metavar="PREFIX",
                    help="write each timestamped capture to PREFIX.<mode>.log")
    ap.add_argument("--empty-numba-cache", action="store_true",
                    help="a new, empty NUMBA_CACHE_DIR for each run")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="-- the command to run")
    args = ap.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        ap.error("give the command after --")
    print(f"cores {len(os.sched_getaffinity(0))}, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}; {' '.join(command)}", flush=True)
    worst_rc = 0
    for mode in (("pty", "pipe") if args.mode == "both" else (args.mode,)):
        env = dict(os.environ)
        with tempfile.TemporaryDirectory() as cache:
            if args.empty_numba_cache:
                env["NUMBA_CACHE_DIR"] = cache
            events, total, code = capture(command, mode, env)
        if args.log:
            with open(f"{args.log}.{mode}.log", "w", encoding="utf-8") as fh:
                fh.writelines(f"{t:9.2f}  {text}\n" for t, text in events)
        found = gaps(events, total)
        longest = found[0]
        print(f"{mode}: exit {code}, {total:.1f} s, {len(events)} pieces of output; largest gap "
              f"{longest[1]:.1f} s at {longest[0]:.1f} s (after {longest[2][:70]!r})")
        for start, seconds, before, after in found:
            if seconds <= args.over:
                break
            print(f"  gap {seconds:6.1f} s at {start:7.1f} s: {before[:80]!r} -> {after[:80]!r}")
            worst_rc = max(worst_rc, 1)
        if code:
            worst_rc = 2
    print(f"load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return worst_rc


if __name__ == "__main__":
    sys.exit(main())

"""CPU-seconds to the first result with an empty numba cache: what a fresh install pays.

Run ``python benchmarks/bench_compile.py [--src SRC] [--repeat 1]``. Each case runs a small
``cartpos train`` in a fresh process with ``NUMBA_CACHE_DIR`` pointing at a new, empty folder
(so numba compiles every kernel the command needs), then again with that folder filled (so
it loads them); the difference of the two CPU times (user + system, from ``wait4``) is the
compile cost. Beside it, ``numba CPU s`` is the CPU-s of numba's own compile events in the
cold run: the compile measured directly, not as a difference of two runs. The cases are the
first built-in reward run and, after it, the first reward expression (which compiles its own
kernel specialisation). ``--src`` puts another checkout's ``src/`` first on ``PYTHONPATH``;
``--before SRC`` measures that checkout too, in turn with this one, so a change is measured
side by side (``--label`` names it in the JSON).

``--load N`` runs N CPU hogs (busy Python processes) beside the measurement, so the first
compile is measured on a busy machine as well as on a quiet one; with N = 0 (the default) the
load is whatever the machine has, which the record states. Prints the machine's cores and
load average beside the numbers; ``--json [PATH]`` also writes the record
(:mod:`records`; default ``benchmarks/records/compile.json``, with ``--load N > 0``
``benchmarks/records/compile-loaded.json``), and ``python docs/generate.py --benchmarks``
quotes both records in the README and docs/benchmarks.md; the compile notice's CPU-s figures
(``cartpos.learn.engine.compile.COMPILE_CPU_S``) are checked against them by a test.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import records

EVENTS = "CARTPOS_BENCH_COMPILE_EVENTS"
"""The variable naming the file where a case writes the CPU-s it spent in numba's compiler."""

CLI = ["-c", f"""
import atexit, os, sys, time
from numba.core import event
_depth, _cpu, _t0 = [0], [0.0], [0.0]
class _Compiles(event.Listener):
    def on_start(self, e):
        if _depth[0] == 0:
            _t0[0] = time.process_time()
        _depth[0] += 1
    def on_end(self, e):
        _depth[0] -= 1
        if _depth[0] == 0:
            _cpu[0] += time.process_time() - _t0[0]
event.register("numba:compile", _Compiles())
atexit.register(lambda: open(os.environ["{EVENTS}"], "w").write(repr(_cpu[0])))
from cartpos.cli.main import main
sys.exit(main(sys.argv[1:]))
"""]
"""``cartpos`` as ``python -c``, so that ``PYTHONPATH`` decides which cartpos runs. It adds up
the CPU-s of numba's outermost ``numba:compile`` events (every function numba compiles, its
callees within) into the file named by :data:`EVENTS`: the compile itself, whatever the rest
of the command costs."""

TRAIN = [*CLI, "train", "--integrator", "euler", "--seeds", "0:2", "--json"]
"""A first result: two runs of the paper's R3 protocol (the work itself takes milliseconds)."""

CASES = (
    ("built-in reward (first train)", [*TRAIN, "--reward", "R3"]),
    ("reward expression (after it)", [*TRAIN, "--reward-expr=-(x_next - r)**2"]),
)


def cpu_of(args: list[str], env: dict[str, str]) -> tuple[float, float, int, float]:
    """Run ``python args``; return (CPU s = user + sys, wall s, exit code, numba CPU s).

    The last is the CPU-s the run spent compiling in numba (:data:`CLI`; NaN if unknown).
    """
    with tempfile.TemporaryDirectory() as tmp:
        events = Path(tmp) / "numba_cpu_s"
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, *args], env={**env, EVENTS: str(events)},
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        numba_s = float(events.read_text()) if events.exists() else float("nan")
    return usage.ru_utime + usage.ru_stime, wall, os.waitstatus_to_exitcode(status), numba_s


def measure(src: str | None, env: dict[str, str]) -> list[dict]:
    """The cases of :data:`CASES` for the cartpos in ``src`` (None: the installed one)."""
    env = dict(env)
    if src:
        env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    cases = []
    with tempfile.TemporaryDirectory() as cache:
        env["NUMBA_CACHE_DIR"] = cache
        for name, case in CASES:
            cold, wall, rc, numba_s = cpu_of(case, env)
            warm, _, rc2, _ = cpu_of(case, env)
            if rc or rc2:
                raise SystemExit(f"bench_compile: {name} exited {rc or rc2} ({src or 'installed'})")
            print(f"{name:<34}{cold:>10.1f}{warm:>13.1f}{cold - warm:>16.1f}{numba_s:>14.1f}"
                  f"{wall:>14.1f}   {src or '(installed cartpos)'}", flush=True)
            cases.append({"case": name, "cold_cpu_s": cold, "warm_cpu_s": warm,
                          "compile_cpu_s": cold - warm, "numba_cpu_s": numba_s,
                          "cold_wall_s": wall})
    return cases


ENGINE = Path(__file__).resolve().parents[1] / "src" / "cartpos" / "learn" / "engine"

MEASURES = (*sorted(f"src/cartpos/learn/engine/{p.name}" for p in ENGINE.glob("*.py")
                    if p.name != "compile.py"),
            "src/cartpos/core/dynamics.py", "src/cartpos/core/pcg64.py",
            "src/cartpos/rewards")
"""The code a first compile compiles: the engine's kernels and the functions they inline.
Not ``compile.py``, which holds the notice quoting these records (the records would otherwise
go stale by being quoted)."""

FIGURES = {"built-in reward (first train)": "first_train",
           "reward expression (after it)": "first_expression"}
"""Case name -> the prefix of its figures in the record."""


@contextlib.contextmanager
def hogs(n: int) -> Iterator[None]:
    """Run ``n`` busy Python processes (one core each) for the duration of the block."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        if procs:
            time.sleep(2.0)  # let them take their cores before the first case starts
        yield
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()


def add_figures(rec: records.Record, cases: list[dict]) -> None:
    """The median compile CPU-s and cold wall s of each case over the repeats."""
    for name, key in FIGURES.items():
        mine = [c for c in cases if c["case"] == name]
        if not mine:
            continue
        rec.figure(f"{key}_compile_cpu_s", statistics.median(c["compile_cpu_s"] for c in mine),
                   "CPU-s", f"compile CPU-s (cold minus warm) of the {name}")
        rec.figure(f"{key}_numba_cpu_s", statistics.median(c["numba_cpu_s"] for c in mine),
                   "CPU-s", f"CPU-s inside numba's compiler (its compile events) of the {name}")
        rec.figure(f"{key}_cold_wall_s", statistics.median(c["cold_wall_s"] for c in mine),
                   "s", f"wall s of the {name} with an empty numba cache")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", default=None, help="a checkout's src/ to import cartpos from")
    ap.add_argument("--before", default=None, metavar="SRC",
                    help="also measure this checkout's src/ (the code before a change), in "
                         "turn with the other, each repeat")
    ap.add_argument("--label", default=None,
                    help="what --before is (e.g. its commit), recorded in the JSON")
    ap.add_argument("--repeat", type=int, default=1, help="fresh caches to measure")
    ap.add_argument("--load", type=int, default=0, metavar="N",
                    help="run N CPU hogs beside the compile (default 0: the load it finds)")
    args, _ = ap.parse_known_args()
    name = "compile-loaded" if args.load > 0 else "compile"
    records.add_json_option(ap, name)
    args = ap.parse_args()
    if args.load < 0:
        raise SystemExit(f"bench_compile: --load {args.load} is negative")
    cores = len(os.sched_getaffinity(0))
    note = (f"{args.load} CPU hog(s) (busy Python processes) ran beside the compile"
            if args.load else "no hog: the load the machine had")
    if args.note:
        note = f"{note}; {args.note}"
    with hogs(args.load):
        rec = records.Record(name, measures=MEASURES, note=note)
        print(f"cores {cores}, load average {' '.join(f'{x:.2f}' for x in rec.load_start)}"
              f"; {note}")
        print("case                              cold CPU s   warm CPU s   compile CPU s   "
              "numba CPU s   cold wall s")
        data: dict = {"hogs": args.load, "repeat": args.repeat, "cases": []}
        if args.before:
            data["before"] = {"src": args.label or args.before, "cases": []}
        for _ in range(args.repeat):
            if args.before:
                data["before"]["cases"] += measure(args.before, dict(os.environ))
            data["cases"] += measure(args.src, dict(os.environ))
        add_figures(rec, data["cases"])
        print(f"load average at the end "
              f"{' '.join(f'{x:.2f}' for x in records.load_average())}")
        if args.json:  # inside the block: the record's end load is the measurement's
            print(f"wrote {rec.write(args.json, data)}")


if __name__ == "__main__":
    main()

"""CPU-seconds to the first result with an empty numba cache: what a fresh install pays.

Run ``python benchmarks/bench_compile.py [--src SRC] [--repeat 1]``. Each case runs a small
``cartpos train`` in a fresh process with ``NUMBA_CACHE_DIR`` pointing at a new, empty folder
(so numba compiles every kernel the command needs), then again with that folder filled (so
it loads them); the difference of the two CPU times (user + system, from ``wait4``) is the
compile cost. The cases are the first built-in reward run and, after it, the first reward
expression (which compiles its own kernel specialisation). ``--src`` puts another checkout's
``src/`` first on ``PYTHONPATH``; ``--before SRC`` measures that checkout too, in turn with
this one, so a change is measured side by side (``--label`` names it in the JSON). Prints the
machine's cores and load average beside the numbers; ``--json PATH`` also writes them, and
``python docs/generate.py`` quotes that file's figures in the README.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import subprocess
import sys
import tempfile
import time

CLI = ["-c", "import sys; from cartpos.cli.main import main; sys.exit(main(sys.argv[1:]))"]
"""``cartpos`` as ``python -c``, so that ``PYTHONPATH`` decides which cartpos runs."""

TRAIN = [*CLI, "train", "--integrator", "euler", "--seeds", "0:2", "--json"]
"""A first result: two runs of the paper's R3 protocol (the work itself takes milliseconds)."""

CASES = (
    ("built-in reward (first train)", [*TRAIN, "--reward", "R3"]),
    ("reward expression (after it)", [*TRAIN, "--reward-expr=-(x_next - r)**2"]),
)


def cpu_of(args: list[str], env: dict[str, str]) -> tuple[float, float, int]:
    """Run ``python args``; return (CPU s = user + sys, wall s, exit code)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, *args], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    return usage.ru_utime + usage.ru_stime, wall, os.waitstatus_to_exitcode(status)


def measure(src: str | None, env: dict[str, str]) -> list[dict]:
    """The cases of :data:`CASES` for the cartpos in ``src`` (None: the installed one)."""
    env = dict(env)
    if src:
        env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    cases = []
    with tempfile.TemporaryDirectory() as cache:
        env["NUMBA_CACHE_DIR"] = cache
        for name, case in CASES:
            cold, wall, rc = cpu_of(case, env)
            warm, _, rc2 = cpu_of(case, env)
            if rc or rc2:
                raise SystemExit(f"bench_compile: {name} exited {rc or rc2} ({src or 'installed'})")
            print(f"{name:<34}{cold:>10.1f}{warm:>13.1f}{cold - warm:>16.1f}{wall:>14.1f}"
                  f"   {src or '(installed cartpos)'}", flush=True)
            cases.append({"case": name, "cold_cpu_s": cold, "warm_cpu_s": warm,
                          "compile_cpu_s": cold - warm, "cold_wall_s": wall})
    return cases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", default=None, help="a checkout's src/ to import cartpos from")
    ap.add_argument("--before", default=None, metavar="SRC",
                    help="also measure this checkout's src/ (the code before a change), in "
                         "turn with the other, each repeat")
    ap.add_argument("--label", default=None,
                    help="what --before is (e.g. its commit), recorded in the JSON")
    ap.add_argument("--repeat", type=int, default=1, help="fresh caches to measure")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()
    cores = len(os.sched_getaffinity(0))
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"cores {cores}, load average {load}")
    print("case                              cold CPU s   warm CPU s   compile CPU s   "
          "cold wall s")
    record = {"date": dt.date.today().isoformat(), "cores": cores,
              "load_start": list(os.getloadavg()), "cases": []}
    if args.before:
        record["before"] = {"src": args.label or args.before, "cases": []}
    for _ in range(args.repeat):
        if args.before:
            record["before"]["cases"] += measure(args.before, dict(os.environ))
        record["cases"] += measure(args.src, dict(os.environ))
    record["load_end"] = list(os.getloadavg())
    print(f"load average at the end {' '.join(f'{x:.2f}' for x in record['load_end'])}")
    if args.json:
        from pathlib import Path

        from cartpos.infra.io import write_json

        write_json(Path(args.json), record)  # atomically


if __name__ == "__main__":
    main()

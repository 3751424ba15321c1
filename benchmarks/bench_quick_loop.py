"""The quick loop's time: ``pytest -m "not slow" -q`` of this checkout, wall and CPU seconds.

Runs the quick loop in a fresh process once to fill numba's cache (``--no-warm`` skips it),
then ``--repeat`` more times, and records the median wall time, the CPU-seconds of the
pytest process and its children, the tests passed and skipped, the cores and the load at both
ends (:mod:`records`). With ``--python PATH`` it uses that interpreter (a virtual environment
without the ``[deep]`` extra, say); the checkout's ``src`` is first on its ``PYTHONPATH``
either way, so the code measured is this checkout's. A run that fails a test records nothing
(exit 1): the figure is the time of a green loop.

``docs/generate.py --benchmarks`` renders DEVELOPERS.md's sentence on the quick loop from the
record ``quick-loop``; ``--name quick-loop-nodeep`` keeps a second record for a run without the
extra (the sentence quotes it too when it exists).

The loop runs as a developer's Python does by default: with its bytecode cache (the warm-up fills
it, beside numba's), even when ``PYTHONDONTWRITEBYTECODE`` is set here; without it every test
that starts ``cartpos`` in a subprocess compiles the package's source again. One test is left out
(:data:`SELF_CHECK`): it fails while this record is stale, which is exactly when it is remade.

Usage::

    python benchmarks/bench_quick_loop.py --json
    python benchmarks/bench_quick_loop.py --python VENV/bin/python --name quick-loop-nodeep --json
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import records

ROOT = Path(__file__).resolve().parents[1]

SELF_CHECK = "tests/test_page_figures.py::test_no_record_is_older_than_the_code_it_measures"
"""The one test left out: it fails while this very record is stale, which is when it is remade."""

COMMAND = ("-m", "pytest", "-m", "not slow", "-q", "-p", "no:cacheprovider", "--deselect",
           SELF_CHECK)
"""The quick loop, as the interpreter's arguments (no cache provider: nothing is written)."""

MEASURES = ("tests", "pyproject.toml", "src/cartpos/learn/engine")
"""What the time depends on first: the tests, their markers and the compiled engine."""

_COUNT = re.compile(r"(\d+) (passed|failed|skipped|errors?|deselected|xfailed|xpassed)")


def counts(summary: str) -> dict[str, int]:
    """The counts of pytest's last summary line: ``{"passed": 812, "skipped": 3, ...}``.

    >>> counts("812 passed, 3 skipped, 140 deselected in 99.10s")
    {'passed': 812, 'skipped': 3, 'deselected': 140}
    """
    lines = [line for line in summary.splitlines() if _COUNT.search(line)]
    if not lines:
        return {}
    return {kind: int(n) for n, kind in _COUNT.findall(lines[-1])}


def run_once(python: str) -> tuple[float, float, dict[str, int]]:
    """One quick loop in a fresh process: ``(wall s, CPU-s of it and its children, counts)``."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT / "src"), *filter(None, [os.environ.get("PYTHONPATH")])]),
        MPLBACKEND="Agg")
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # Python's default: the bytecode cache is kept
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([python, *COMMAND], cwd=ROOT, env=env, capture_output=True, text=True,
                         check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    found = counts(out.stdout)
    if out.returncode != 0 or found.get("failed") or found.get("error") or found.get("errors"):
        tail = "\n".join(out.stdout.splitlines()[-15:])
        sys.exit(f"the quick loop is not green (exit {out.returncode}):\n{tail}")
    return wall, cpu, found


def main(argv: list[str] | None = None) -> int:
    """``python benchmarks/bench_quick_loop.py``: time the quick loop; ``--json`` records it."""
    ap = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    ap.add_argument("--python", default=sys.executable,
                    help="the interpreter to run pytest with (default: this one)")
    ap.add_argument("--repeat", type=int, default=1, help="timed runs after the warm-up")
    ap.add_argument("--no-warm", action="store_true",
                    help="no warm-up run (the first timed run may compile)")
    ap.add_argument("--name", default="quick-loop", help="the record's name")
    records.add_json_option(ap, "quick-loop")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, not {args.repeat}")
    command = None  # this process's command line, but no path of this machine's interpreter
    if args.python != sys.executable:
        command = records._command().replace(args.python, "VENV/bin/python")
    rec = records.Record(args.name, MEASURES, note=args.note, command=command)
    if not args.no_warm:
        print("warm-up run (fills the numba cache) ...", flush=True)
        run_once(args.python)
    runs = []
    for k in range(args.repeat):
        wall, cpu, found = run_once(args.python)
        runs.append({"wall_s": wall, "cpu_s": cpu, **found})
        print(f"run {k + 1}: {wall:.1f} s wall, {cpu:.1f} CPU-s, {found}", flush=True)
    deep = subprocess.run([args.python, "-c", "import torch, stable_baselines3"],
                          capture_output=True, check=False).returncode == 0
    rec.figure("quick_loop_wall_s", statistics.median(r["wall_s"] for r in runs), "s",
               "wall time of pytest -m 'not slow' -q, warm numba cache (median)")
    rec.figure("quick_loop_cpu_s", statistics.median(r["cpu_s"] for r in runs), "CPU-s",
               "CPU time of it (user + system, with its children; median)")
    rec.figure("quick_loop_passed", runs[-1].get("passed", 0), "count", "tests passed")
    rec.figure("quick_loop_skipped", runs[-1].get("skipped", 0), "count", "tests skipped")
    data = {"runs": runs, "deep_extra": deep, "warm_up": not args.no_warm,
            "bytecode_cache": True, "deselected_test": SELF_CHECK}
    if args.json:
        target = Path(args.json)
        if args.name != "quick-loop" and target.name == "quick-loop.json":
            target = target.with_name(f"{args.name}.json")
        print(f"wrote {rec.write(target, data)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""A rerun of ``cartpos reproduce`` with nothing new to train, against the first run.

Run ``python benchmarks/bench_rerun.py [--seeds N] [--src SRC] [--json PATH] [-- ARGS]``. In a
new temporary folder it runs ``cartpos reproduce --seeds 0:N --no-progress ARGS`` twice, each in
a fresh process, and records both wall times (the process's, start-up included), their CPU
times, their ratio (rerun / first), whether ``claims.json`` kept its bytes and which parts the
rerun reused (its ``timings.json``). Both runs share the numba cache, so the first pays no
compile of an installed cartpos (a compile would only make the ratio look better). Prints
the machine's cores and load average beside the figures; ``--json PATH`` writes them as one
record (value = the ratio), atomically.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = ["-c", "import sys; from cartpos.cli.main import main; sys.exit(main(sys.argv[1:]))"]
"""``cartpos`` as ``python -c``, so that ``PYTHONPATH`` decides which cartpos runs."""


def timed(args: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Run ``python args`` (output discarded); return (wall s, CPU s = user + sys)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, *args], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    rc = os.waitstatus_to_exitcode(status)
    if rc:
        raise SystemExit(f"bench_rerun: {' '.join(args[2:])} exited {rc}")
    return wall, usage.ru_utime + usage.ru_stime


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds 0 .. N-1 (20)")
    ap.add_argument("--src", default=None, help="a checkout's src/ to import cartpos from")
    ap.add_argument("--json", default=None, help="also write the record to this JSON file")
    ap.add_argument("extra", nargs="*", help="more reproduce arguments (after --)")
    args = ap.parse_args()
    env = dict(os.environ)
    if args.src:
        env["PYTHONPATH"] = os.path.abspath(args.src) + os.pathsep + env.get("PYTHONPATH", "")
    cores = len(os.sched_getaffinity(0))
    record = {"benchmark": "bench_rerun", "unit": "x (rerun wall / first wall)",
              "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
              "commit": _commit(), "cores": cores, "load_start": list(os.getloadavg())}
    print(f"cores {cores}, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "results"
        command = ["reproduce", "--seeds", f"0:{args.seeds}", "--out", str(out),
                   "--no-progress", *args.extra]
        record["command"] = "cartpos " + " ".join(
            a if a != str(out) else "TMP" for a in command)
        first_wall, first_cpu = timed([*CLI, *command], env)
        claims = (out / "claims.json").read_bytes()
        print(f"first run   {first_wall:8.1f} s wall {first_cpu:8.1f} CPU-s", flush=True)
        rerun_wall, rerun_cpu = timed([*CLI, *command], env)
        print(f"second run  {rerun_wall:8.1f} s wall {rerun_cpu:8.1f} CPU-s", flush=True)
        timing = json.loads((out / "timings.json").read_text(encoding="utf-8"))
        record.update(
            value=round(rerun_wall / first_wall, 4), first_wall_s=round(first_wall, 2),
            rerun_wall_s=round(rerun_wall, 2), first_cpu_s=round(first_cpu, 2),
            rerun_cpu_s=round(rerun_cpu, 2),
            claims_identical=(out / "claims.json").read_bytes() == claims,
            reused=timing.get("reused"), rerun_trained_runs=timing.get("trained_runs"))
    record["load_end"] = list(os.getloadavg())
    print(f"ratio {record['value']:.3f} (rerun / first); claims.json identical: "
          f"{record['claims_identical']}; reused: {', '.join(record['reused'] or [])}")
    print(f"load average at the end {' '.join(f'{x:.2f}' for x in record['load_end'])}")
    if args.json:
        from cartpos.infra.io import write_json

        write_json(Path(args.json), record)  # atomically


if __name__ == "__main__":
    main()

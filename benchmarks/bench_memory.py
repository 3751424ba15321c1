"""Peak memory of ``cartpos train --seeds`` against the number of runs, and the estimate.

Run ``python benchmarks/bench_memory.py [--runs 256 2048 8192]``. Each size runs
``cartpos train --seeds 0:N --out DIR`` (the paper's protocol) in a fresh process and reports
that process's peak resident memory (``ru_maxrss`` from ``wait4``) beside the estimate of
:func:`cartpos.infra.resources.train_memory` (which leaves the interpreter and libraries out). With
the runs trained and written chunk by chunk the peak should not grow with ``N`` beyond about
200 bytes a run. Prints the machine's cores and load average beside the numbers.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import records

MEASURES = ("src/cartpos/learn", "src/cartpos/cli/train.py", "src/cartpos/infra/resources.py",
            "src/cartpos/infra/pages.py", "src/cartpos/core/pcg64.py")
"""The code the figures depend on (a change to it makes the record stale)."""


def peak_of(cmd: list[str]) -> tuple[float, float, int]:
    """Run ``cmd``; return (wall s, peak RSS MB, exit code)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    return time.perf_counter() - t0, usage.ru_maxrss / 1024, os.waitstatus_to_exitcode(status)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, nargs="+", default=[256, 2048, 8192])
    records.add_json_option(ap, "memory")
    args = ap.parse_args()
    rec = records.Record("memory", measures=MEASURES, note=args.note)
    from cartpos.infra.resources import fmt_bytes, train_memory
    from cartpos.learn.train_config import TrainConfig

    cores = len(os.sched_getaffinity(0))
    print(f"cores {cores}, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("runs    wall s   peak RSS   estimate (data only)")
    for n in args.runs:
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, "-m", "cartpos.cli.main", "train", "--seeds", f"0:{n}",
                   "--no-progress", "--out", os.path.join(tmp, "out")]
            wall, peak, code = peak_of(cmd)
        est = train_memory(TrainConfig(), "compiled", runs=n, chunk=256, threads=cores, out=True)
        flag = "" if code == 0 else f"  (exit {code})"
        print(f"{n:>6}  {wall:>7.1f}  {peak:>6.0f} MB   {fmt_bytes(est)}{flag}")
        if code == 0:
            rec.figure(f"peak_mb_{n}", peak, "MB",
                       f"peak resident memory of cartpos train --seeds 0:{n} --out DIR")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        print(f"wrote {rec.write(args.json)}")


if __name__ == "__main__":
    main()

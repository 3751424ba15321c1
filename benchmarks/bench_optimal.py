"""Wall time of the optimum (``cartpos.control.optimal``) at the paper's settings, per integrator.

Run ``python benchmarks/bench_optimal.py [--repeat N]``. For each integrator it times
``optimum_summary(..., paper_settings=True, continuous=False)`` (minimum times, rest, the
three best rewards) after one warm-up call (numba compiles the searches on first use), and
the independent exhaustive reference (``exhaustive_reference``) on 11 voltages over 4 steps.
The machine's cores and load are printed beside the numbers.
"""

from __future__ import annotations

import argparse
import os
import time

import records
from cartpos.control.optimal import exhaustive_reference, optimum_summary
from cartpos.core.dynamics import INTEGRATORS, CartParams
from cartpos.learn.train_config import voltage_grid

MEASURES = ("src/cartpos/control/optimal", "src/cartpos/core/dynamics.py")
"""The code the figures depend on (a change to it makes the record stale)."""


def best_of(fn, repeat: int) -> float:
    """Fastest of ``repeat`` wall times of ``fn()``, in s."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timings per item (best is kept)")
    records.add_json_option(ap, "optimal")
    args = ap.parse_args()
    rec = records.Record("optimal", measures=MEASURES, note=args.note)
    print(f"machine: {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    p = CartParams()
    optimum_summary(p, "euler", continuous=False, timings=False)  # compile
    print("| integrator | optimum, paper settings (s) | all proven | reference, 11^4 (s) |")
    print("|---|---|---|---|")
    for integ in INTEGRATORS:
        out = optimum_summary(p, integ, continuous=False, timings=False, paper_settings=True)
        t_opt = best_of(lambda i=integ: optimum_summary(p, i, continuous=False, timings=False,
                                                        paper_settings=True), args.repeat)
        t_ref = best_of(lambda i=integ: exhaustive_reference(p, i, voltage_grid(), 4), 1)
        print(f"| {integ} | {t_opt:.3f} | {all(out['proven'].values())} | {t_ref:.2f} |")
        key = integ.replace("-", "_")
        rec.figure(f"{key}_optimum_s", t_opt, "s",
                   f"{integ}: the optimum at the paper's settings, best of {args.repeat}")
        rec.figure(f"{key}_reference_s", t_ref, "s",
                   f"{integ}: the exhaustive reference over 11 voltages and 4 steps")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        print(f"wrote {rec.write(args.json)}")


if __name__ == "__main__":
    main()

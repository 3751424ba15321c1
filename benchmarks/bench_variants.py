"""Cost of the implementation-variant switches in the compiled engine.

Run ``python benchmarks/bench_variants.py [--runs N] [--baseline-src DIR]``. On the paper's
protocol (R3, paper-code, 100 x 30 x 50) on one thread, it measures the engine's CPU time per
agent step (``time.process_time``, less sensitive to other load than wall time):

* for the default config (every switch at the paper's text) and for each variant;
* with ``--baseline-src DIR`` (the ``src`` folder of a checkout before the switches, its
  kernels compiled), the default config under that code too, alternating the two trees in
  fresh processes ``--repeat`` times, and the ratio of the best times.

It prints the machine's cores and load average beside the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import records

MEASURES = ("src/cartpos/learn/engine", "src/cartpos/infra/pages.py", "src/cartpos/core/pcg64.py")
"""The code the figures depend on (a change to it makes the record stale)."""

CHILD = r"""
import json, sys, time
from cartpos.learn.train_config import TrainConfig
from cartpos.learn.engine import train_batch
n, changes = int(sys.argv[1]), json.loads(sys.argv[2])
base = TrainConfig(reward="sparse", integrator="paper-code", **changes)
configs = [base.replace(seed=s) for s in range(10_000, 10_000 + n)]
train_batch(configs[:2], threads=1)  # load the kernels
c0 = time.process_time()
b = train_batch(configs, threads=1)
cpu = time.process_time() - c0
print(json.dumps({"cpu_s": cpu, "steps": int(b.total_steps.sum())}))
"""

VARIANTS = [
    {}, {"ties": "last"}, {"ties": "random"}, {"reward_of": "left"}, {"on_leave": "bootstrap"},
    {"on_cut": "terminal"}, {"q_init": 1.0}, {"eps_clock": "round", "n_train": 600},
    {"state": "round:1"}, {"bounds_check": "before"},
]


def run(src: Path, n: int, changes: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", CHILD, str(n), json.dumps(changes)], env=env,
                         check=True, capture_output=True, text=True).stdout
    r = json.loads(out.strip().splitlines()[-1])
    r["ns_per_step"] = 1e9 * r["cpu_s"] / r["steps"]
    return r


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--baseline-src", type=Path, default=None)
    records.add_json_option(p, "variants")
    args = p.parse_args()
    rec = records.Record("variants", measures=MEASURES, note=args.note)
    here = Path(__file__).resolve().parents[1] / "src"
    print(f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.2f} at the start")
    if args.baseline_src is not None:
        best = {"baseline": [], "this tree": []}
        for _ in range(args.repeat):
            best["baseline"].append(run(args.baseline_src, args.runs, {})["ns_per_step"])
            best["this tree"].append(run(here, args.runs, {})["ns_per_step"])
        for name, v in best.items():
            print(f"default config, {name}: best {min(v):.1f} ns CPU per step "
                  f"({', '.join(f'{x:.1f}' for x in v)})")
        print(f"ratio this tree / baseline: {min(best['this tree']) / min(best['baseline']):.3f}")
        rec.figure("this_tree_over_baseline", min(best["this tree"]) / min(best["baseline"]),
                   "x", "best CPU ns per step of this tree over the baseline's (default config)")
    for changes in VARIANTS:
        r = run(here, args.runs, changes)
        label = ", ".join(f"{k}={v}" for k, v in changes.items()) or "default"
        print(f"{label}: {r['ns_per_step']:.1f} ns CPU per step ({r['steps']} steps)")
        key = "_".join(f"{k}_{v}" for k, v in changes.items()) or "default"
        rec.figure(re.sub(r"\W+", "_", key) + "_ns_per_step", r["ns_per_step"], "ns",
                   f"{label}: CPU ns per agent step, one thread, {args.runs} runs")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    if args.json:
        print(f"wrote {rec.write(args.json)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Throughput of reward expressions and user functions against the built-in rewards.

Run ``python benchmarks/bench_rewards.py [--runs N] [--repeat K] [--threads T]``. Each reward
is trained with ``cartpos.learn.engine.train_batch`` on the paper's protocol (100 samples x 30
rounds x 50 steps, n_train 30000, ``paper-code``) for ``N`` seeds, three ways:

* the built-in reward (``quadratic`` = R1, ``sparse`` = R3);
* the same reward as an expression (``expr:...``), interpreted in the kernel;
* the same reward as a ``module:function`` (a numba ``cfunc`` called by the kernel);

plus a transition reward (R1 with an effort penalty) as an expression and as a function, and
R1 and R3 shaped by the potential ``-abs(x - r)`` (the kernels' shaped specialisation;
their ratio is to the unshaped built-in). The
variants are timed in turn, ``K`` times, and the best of each is reported, as agent-steps per
second of wall time and per CPU-second (the latter moves much less when other work shares the
machine), next to the ratio to the built-in per CPU-second (the goal: an expression at no less
than half the built-in's throughput). The benchmark also checks that the three forms of one
reward train identical runs. Figures are agent-steps (rounds end early when the cart leaves
the track). The machine's cores and load average are printed beside the numbers.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

import records

MODULE = textwrap.dedent('''
    def quadratic(x, r):
        d = x - r
        return -(d * d)


    def sparse(x, r):
        if r - 0.1 < x < r + 0.1:
            return 5.0
        if r - 1.0 <= x <= r + 1.0:
            return 1.0
        return 0.0


    def effort(x, v, V, x_next, v_next, r, dt):
        d = x_next - r
        return -(d * d) - 0.1 * (V * V)
''')

VARIANTS = [
    # (label, reward spec, the built-in it equals or None)
    ("R1 built-in", "quadratic", None),
    ("R1 expression", "expr:-(x_next - r)**2", "quadratic"),
    ("R1 function", "bench_rewards_mod:quadratic", "quadratic"),
    ("R3 built-in", "sparse", None),
    ("R3 expression", "expr:5 if r - 0.1 < x_next < r + 0.1 else "
                      "(1 if r - 1 <= x_next <= r + 1 else 0)", "sparse"),
    ("R3 function", "bench_rewards_mod:sparse", "sparse"),
    ("R1 + effort expression", "expr:-(x_next - r)**2 - 0.1*V**2", None),
    ("R1 + effort function", "bench_rewards_mod:effort", "expr:-(x_next - r)**2 - 0.1*V**2"),
    ("R1 built-in + potential", "quadratic", None),
    ("R3 built-in + potential", "sparse", None),
]

MEASURES = ("src/cartpos/learn/engine", "src/cartpos/rewards", "src/cartpos/infra/pages.py",
            "src/cartpos/core/pcg64.py")
"""The code the figures depend on (a change to it makes the record stale)."""

POTENTIAL = "-abs(x - r)"
"""The potential of the shaped variants (those whose label says ``+ potential``)."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=500, help="seeds per reward (500)")
    ap.add_argument("--repeat", type=int, default=3, help="timings per reward (3)")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (all)")
    records.add_json_option(ap, "rewards")
    args = ap.parse_args(argv)
    args.record = records.Record("rewards", measures=MEASURES, note=args.note)

    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "bench_rewards_mod.py").write_text(MODULE)
        sys.path.insert(0, tmp)
        return run(args)


def run(args) -> int:
    import numba

    from cartpos.learn.engine import ensure_compiled, train_batch
    from cartpos.learn.train_config import TrainConfig

    ensure_compiled(programs=True, potentials=True)
    base = TrainConfig(integrator="paper-code")
    batches = {label: [base.replace(reward=spec, seed=s, potential=POTENTIAL if
                                    label.endswith("potential") else "")
                       for s in range(args.runs)]
               for label, spec, _ in VARIANTS}
    for configs in batches.values():  # compile user functions, warm caches
        train_batch(configs[:2], threads=args.threads)
    best: dict[str, float] = {}
    best_cpu: dict[str, float] = {}
    steps: dict[str, int] = {}
    totals: dict[str, np.ndarray] = {}
    for _ in range(args.repeat):
        for label, _, _ in VARIANTS:
            c0 = time.process_time()
            t0 = time.perf_counter()
            b = train_batch(batches[label], threads=args.threads)
            el = time.perf_counter() - t0
            best[label] = min(best.get(label, np.inf), el)
            best_cpu[label] = min(best_cpu.get(label, np.inf), time.process_time() - c0)
            steps[label] = int(b.total_steps.sum())
            totals[label] = b.round_totals

    threads = args.threads or numba.config.NUMBA_NUM_THREADS
    print(f"machine: {os.cpu_count()} cores, numba {numba.__version__}, {threads} threads, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"paper protocol, {args.runs} runs per reward, best of {args.repeat}")
    print(f"{'reward':<26}{'steps/s (wall)':>16}{'steps/CPU-s':>14}{'vs built-in':>13}"
          "  identical runs")
    ok = True
    label_of = {spec: label for label, spec, _ in VARIANTS if "potential" not in label}
    for label, spec, equal_to in VARIANTS:
        rate = steps[label] / best[label]
        cpu_rate = steps[label] / best_cpu[label]
        ratio = ""
        builtin = {"R1": "R1 built-in", "R3": "R3 built-in"}.get(label[:2])
        if builtin and label != builtin:
            r = cpu_rate / (steps[builtin] / best_cpu[builtin])
            ratio = f"{r:.2f}x"
            args.record.figure(_key(label), r, "x", f"{label}: agent-steps per CPU-s over "
                               f"{builtin}'s ({args.runs} runs, best of {args.repeat})")
            if spec.startswith("expr:") and r < 0.5:
                ok = False
        same = ""
        if equal_to is not None:
            same = "yes" if np.array_equal(totals[label], totals[label_of[equal_to]]) else "NO"
        print(f"{label:<26}{rate / 1e6:>14.1f} M{cpu_rate / 1e6:>12.1f} M{ratio:>13}  {same}")
    print(f"goal (expressions >= 0.5x the built-in): {'met' if ok else 'NOT met'}")
    builtin_rate = steps["R1 built-in"] / best_cpu["R1 built-in"]
    args.record.figure("r1_builtin_m_steps_per_cpu_s", builtin_rate / 1e6, "M steps/CPU-s",
                       f"R1 built-in: M agent-steps per CPU-s on {threads} threads")
    if args.json:
        data = {"runs": args.runs, "repeat": args.repeat, "threads": threads}
        print(f"wrote {args.record.write(args.json, data)}")
    return 0


def _key(label: str) -> str:
    """A label as a figure key: ``"R1 + effort function"`` -> ``r1_effort_function_ratio``."""
    return "_".join(w for w in label.lower().replace("+", " ").replace("-", " ").split()) + "_ratio"


if __name__ == "__main__":
    raise SystemExit(main())

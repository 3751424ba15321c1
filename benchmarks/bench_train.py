"""Throughput of the training paths: the gap to the bare protocol, and the engine's own figures.

Run ``python benchmarks/bench_train.py [--gap-runs N] [--rounds R]`` (the default: 2000 runs,
3 rounds, several minutes on 2 cores): the gap between a bare numba sketch of the protocol,
``train_batch``, ``cartpos train --seeds`` and ``cartpos study run`` on the same runs, interleaved
(:mod:`train_gap`; record ``benchmarks/train_gap.json``).

Run ``python benchmarks/bench_train.py --engine-report [--runs N]`` for the engine's figures
below. Everything is measured in this one run on
this machine, on the paper's protocol (100 samples x 30 rounds x 50 steps, n_train 30000) with
R3 (sparse) and the paper-code integrator:

* the engine (``cartpos.learn.engine.train_batch``) on one thread and on all cores, ``N`` seeds;
* the reference implementation (``cartpos.learn.qlearning.train_reference``);
* a plain Gymnasium loop: ``gym.make("cartpos/CartPosition-v0", integrator="paper-code",
  reward="sparse")`` stepped by a dict-based tabular Q-learning loop as a user would write it;
* ``cartpos reproduce --seeds 1000`` wall time, compile included, if that command exists;
* peak memory (``ru_maxrss`` of a fresh process) for 100 and ``N`` runs, next to the bytes of
  the results kept, to show memory does not grow with the seeds beyond those results.

Figures are agent-steps per second (steps actually taken: rounds end early when the cart
leaves the track).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np


def paper_configs(n: int, first_seed: int = 0):
    from cartpos.learn.train_config import TrainConfig

    base = TrainConfig(reward="sparse", integrator="paper-code")
    return [base.replace(seed=s) for s in range(first_seed, first_seed + n)]


def bench_engine(n: int, threads: int | None, repeat: int = 1) -> dict:
    """Engine on ``n`` paper runs; the fastest of ``repeat`` timings (all are recorded)."""
    import numba

    from cartpos.learn.engine import train_batch

    configs = paper_configs(n, first_seed=10_000)
    walls, cpus = [], []
    for _ in range(repeat):
        c0 = time.process_time()
        t0 = time.perf_counter()
        b = train_batch(configs, threads=threads)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    best = int(np.argmin(walls))
    el, cpu = walls[best], cpus[best]
    steps = int(b.total_steps.sum())
    used = threads if threads is not None else numba.config.NUMBA_NUM_THREADS
    return {"runs": n, "threads": used, "steps": steps, "seconds": el, "steps_per_s": steps / el,
            "cpu_s": cpu, "cpu_share": cpu / (el * used), "steps_per_cpu_s": steps / cpu,
            "all_seconds": walls}


def bench_reference(n: int) -> dict:
    from cartpos.learn.qlearning import train_reference

    steps, el = 0, 0.0
    for c in paper_configs(n):
        t0 = time.perf_counter()
        r = train_reference(c)
        el += time.perf_counter() - t0
        steps += int(r.total_steps)
    return {"runs": n, "steps": steps, "seconds": el, "steps_per_s": steps / el}


def gym_q_learning(samples: int, seed: int = 0) -> tuple[int, float]:
    """The paper's protocol on the Gymnasium env, written as a user would (dict Q-table)."""
    import gymnasium as gym

    import cartpos  # noqa: F401  (registers the environment)

    env = gym.make("cartpos/CartPosition-v0", integrator="paper-code", reward="sparse")
    n_actions = env.action_space.n
    rng = np.random.default_rng(seed)
    q = defaultdict(lambda: np.zeros(n_actions))
    lr, gamma, eps, n_train = 0.05, 0.9, 1.0, 30000
    t = 0
    t0 = time.perf_counter()
    for _sample in range(samples):
        for _round in range(30):
            obs, _ = env.reset()
            s = float(obs[0])
            done = False
            while not done:
                if rng.random() > eps:
                    a = int(np.argmax(q[s]))
                else:
                    a = int(rng.integers(n_actions))
                obs, r, terminated, truncated, _ = env.step(a)
                s2 = float(obs[0])
                target = r if terminated else r + gamma * np.max(q[s2])
                q[s][a] += lr * (target - q[s][a])
                s = s2
                done = terminated or truncated
                t += 1
                # Lin's schedule (the paper's equation 5)
                if t < 0.3 * n_train or 0.7 * n_train <= t < n_train:
                    eps -= 1.0 / (3 * n_train)
                elif t < 0.7 * n_train:
                    eps -= 2.0 / n_train
                else:
                    eps = 0.0
                eps = max(eps, 0.0)
    return t, time.perf_counter() - t0


def bench_gym(samples: int) -> dict:
    steps, el = gym_q_learning(samples)
    return {"samples": samples, "steps": steps, "seconds": el, "steps_per_s": steps / el}


def bench_reproduce(timeout: float) -> dict:
    """``cartpos reproduce --seeds 1000`` in a fresh process, if the command exists."""
    cmd = [sys.executable, "-m", "cartpos.cli.main", "reproduce"]
    probe = subprocess.run([*cmd, "--help"], capture_output=True, text=True)
    if probe.returncode != 0:
        return {"available": False, "note": "cartpos reproduce is not installed here"}
    with tempfile.TemporaryDirectory() as out:
        argv = [*cmd, "--seeds", "1000", "--out", out]
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"available": True, "timed_out": True, "seconds": time.perf_counter() - t0}
        el = time.perf_counter() - t0
    return {"available": True, "timed_out": False,
            "command": "cartpos reproduce --seeds 1000 --out DIR",
            "returncode": proc.returncode, "seconds": el,
            "stderr_tail": proc.stderr.strip().splitlines()[-3:]}


def _status_kib(field: str) -> int | None:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def memory_probe(n: int) -> dict:
    """Train ``n`` paper runs in this (fresh) process; report its peak RSS and result bytes.

    The kernel's high-water mark is reset (``/proc/self/clear_refs``) after the imports and a
    warm-up call, so the peak is the training's own; ``ru_maxrss`` (whole process) is kept too.
    """
    import tracemalloc

    from cartpos.learn.engine import train_batch

    configs = paper_configs(n)
    train_batch(paper_configs(2))  # load the kernels from the cache
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as fh:
            fh.write("5")
        reset = True
    except OSError:
        reset = False
    rss_before = _status_kib("VmRSS")
    tracemalloc.start()
    b = train_batch(configs)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    kept = sum(a.nbytes for a in (
        b.learning_curves, b.round_totals, b.round_lengths, b.greedy_positions,
        b.greedy_velocities, b.greedy_voltages, b.greedy_rewards, b.greedy_terminated,
        b.total_steps, b.n_states, b.kept_positions, b.kept_velocities, b.kept_voltages))
    return {"runs": n, "rss_before_kib": rss_before,
            "peak_rss_kib": _status_kib("VmHWM") if reset else None,
            "ru_maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
            "tracemalloc_peak_bytes": traced_peak, "result_bytes": kept}


def bench_memory(sizes: list[int]) -> list[dict]:
    rows = []
    for n in sizes:
        proc = subprocess.run([sys.executable, __file__, "--memory-probe", str(n)],
                              capture_output=True, text=True, check=True)
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return rows


def fmt_rate(x: float) -> str:
    return f"{x / 1e6:10.3f} M steps/s"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="engine runs (seeds) (1000)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="engine timings per setting; the fastest is reported (3)")
    ap.add_argument("--ref-runs", type=int, default=3, help="reference runs (3)")
    ap.add_argument("--gym-samples", type=int, default=100,
                    help="samples of the Gymnasium loop (100 = the full protocol)")
    ap.add_argument("--no-reproduce", action="store_true", help="skip cartpos reproduce")
    ap.add_argument("--reproduce-timeout", type=float, default=600.0,
                    help="give up on cartpos reproduce after this many seconds (600)")
    ap.add_argument("--no-memory", action="store_true", help="skip the memory probes")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    ap.add_argument("--memory-probe", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--engine-report", action="store_true",
                    help="the engine's figures (reference, Gymnasium, memory) instead of the gap")
    ap.add_argument("--gap-runs", type=int, default=2000,
                    help="runs of the gap benchmark (2000: train --seeds 0:2000)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the gap (3)")
    ap.add_argument("--before", default=None, metavar="SRC",
                    help="also time train_batch of this checkout's src/ (the code before a "
                         "change) in the gap's rounds, in a process of its own")
    ap.add_argument("--gap-json", default=str(Path(__file__).with_name("train_gap.json")),
                    help="record of the gap benchmark (benchmarks/train_gap.json)")
    args = ap.parse_args(argv)
    if args.memory_probe is not None:
        print(json.dumps(memory_probe(args.memory_probe)))
        return 0
    if not args.engine_report:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import train_gap

        return train_gap.main(args.gap_runs, args.rounds, args.gap_json,
                              sys.argv[1:] if argv is None else argv, args.before)

    import numba

    from cartpos.learn.engine import train_batch

    print(f"machine: {os.cpu_count()} cores, numba {numba.__version__}, "
          f"{numba.config.NUMBA_NUM_THREADS} numba threads; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("figures: agent-steps per second of wall time (steps actually taken)")
    print("protocol: paper (100 samples x 30 rounds x 50 steps, n_train 30000), R3 sparse, "
          "paper-code integrator, exact keys")
    t0 = time.perf_counter()
    train_batch(paper_configs(2))
    first = time.perf_counter() - t0
    print(f"engine first call (load from cache or compile): {first:.2f} s")
    res: dict = {"first_call_s": first}
    res["engine_1"] = bench_engine(args.runs, threads=1, repeat=args.repeat)
    res["engine_all"] = bench_engine(args.runs, threads=None, repeat=args.repeat)
    res["reference"] = bench_reference(args.ref_runs)
    res["gym"] = bench_gym(args.gym_samples)
    e1, ea = res["engine_1"], res["engine_all"]
    ref, gym = res["reference"], res["gym"]
    print()
    for e in (e1, ea):
        label = f"engine, {e['threads']} thread{'s' if e['threads'] > 1 else ''}"
        print(f"{label:28s} {fmt_rate(e['steps_per_s'])}  ({e['runs']} runs, {e['steps']} "
              f"steps, {e['seconds']:.2f} s wall; got {100 * e['cpu_share']:.0f}% of "
              f"{e['threads']} core{'s' if e['threads'] > 1 else ''}: "
              f"{e['steps_per_cpu_s'] / 1e6:.1f} M steps per CPU-second; fastest of "
              f"{', '.join(f'{w:.2f}' for w in e['all_seconds'])} s)")
    print(f"{'reference (plain Python)':28s} {fmt_rate(ref['steps_per_s'])}  "
          f"({ref['runs']} runs, {ref['steps']} steps, {ref['seconds']:.2f} s)")
    print(f"{'Gymnasium + dict Q loop':28s} {fmt_rate(gym['steps_per_s'])}  "
          f"({gym['samples']} samples, {gym['steps']} steps, {gym['seconds']:.2f} s)")
    print()
    ratios = {
        "engine_all / gym": ea["steps_per_s"] / gym["steps_per_s"],
        "engine_1 / gym": e1["steps_per_s"] / gym["steps_per_s"],
        "engine_all / reference": ea["steps_per_s"] / ref["steps_per_s"],
        "engine_1 / reference": e1["steps_per_s"] / ref["steps_per_s"],
        "engine_all / engine_1": ea["steps_per_s"] / e1["steps_per_s"],
        "reference / gym": ref["steps_per_s"] / gym["steps_per_s"],
    }
    res["ratios"] = ratios
    for k, v in ratios.items():
        print(f"{k:28s} {v:10.1f}x")
    print()
    ok50 = ea["steps_per_s"] >= 50e6
    ok200 = ratios["engine_all / gym"] >= 200
    print(f"target >= 50 M steps/s on all cores: {'met' if ok50 else 'NOT met'}; "
          f"target >= 200x Gymnasium loop: {'met' if ok200 else 'NOT met'}")
    if not args.no_reproduce:
        rep = bench_reproduce(args.reproduce_timeout)
        res["reproduce"] = rep
        if rep["available"] and rep["timed_out"]:
            print(f"cartpos reproduce --seeds 1000: not done after {rep['seconds']:.0f} s "
                  "(stopped)")
        elif rep["available"]:
            print(f"cartpos reproduce --seeds 1000: {rep['seconds']:.1f} s wall, compile or "
                  f"cache load included (exit {rep['returncode']})")
        else:
            print(f"cartpos reproduce --seeds 1000: skipped ({rep['note']})")
    if not args.no_memory:
        sizes = sorted({128, args.runs, 2 * args.runs})
        mem = bench_memory(sizes)
        res["memory"] = mem
        print()
        print("peak memory of a fresh process training N paper runs (results kept: curves, "
              "round totals/lengths, greedy rollout):")
        for m in mem:
            peak = m["peak_rss_kib"] if m["peak_rss_kib"] is not None else m["ru_maxrss_kib"]
            print(f"  N = {m['runs']:5d}: RSS before {m['rss_before_kib'] / 1024:6.1f} MiB, "
                  f"peak while training {peak / 1024:6.1f} MiB (+"
                  f"{(peak - m['rss_before_kib']) / 1024:5.1f} MiB); results kept "
                  f"{m['result_bytes'] / 2**20:5.1f} MiB; numpy peak (tracemalloc) "
                  f"{m['tracemalloc_peak_bytes'] / 2**20:5.1f} MiB; ru_maxrss "
                  f"{m['ru_maxrss_kib'] / 1024:6.1f} MiB")
        if len(mem) > 1:
            a, b = mem[0], mem[-1]

            def extra(m: dict) -> float:
                peak = m["peak_rss_kib"] or m["ru_maxrss_kib"]
                return (peak - m["rss_before_kib"]) / 1024 - m["result_bytes"] / 2**20

            print(f"  training peak beyond the results kept: {extra(a):.1f} MiB at N = "
                  f"{a['runs']}, {extra(b):.1f} MiB at N = {b['runs']} (chunks of "
                  "128 runs' random draws and the per-thread workspaces)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=2, sort_keys=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

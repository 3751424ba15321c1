"""Env steps per second: the native vector env against ``SyncVectorEnv`` of the single env.

Run ``python benchmarks/bench_vector_env.py [--seconds S] [--reward R] [--integrator I]``.
Both are built by ``gymnasium.make_vec("cartpos/CartPosition-v0", num_envs=N, ...)``, with
``vectorization_mode="vector_entry_point"`` (:class:`cartpos.envs.vector_env.CartPositionVectorEnv`)
and ``"sync"`` (``N`` single envs behind ``TimeLimit``), in this one run on this machine, at
N = 1, 64, 1024 and 4096, stepped with the same pre-drawn uniformly random discrete actions
(episodes end and autoreset as in training). A figure is env steps (``N`` per ``step`` call)
per second of wall time, the best of ``--repeat`` timed stretches of about ``--seconds`` s.
The machine's cores and load average are printed beside the numbers.

Then, side by side at ``--reward-envs`` sub-environments (4096) of the native vector env, the
kinds of reward: the built-in ``sparse``, an expression, a user function (both compiled, by
:mod:`cartpos.learn.engine.envscore`), and the built-in and the expression shaped by a potential;
each with its ratio to the built-in's throughput (``--reward-envs 0`` skips this).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

SIZES = (1, 64, 1024, 4096)


def machine() -> dict:
    """Cores, load average, CPU model, Python and library versions."""
    import gymnasium

    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh
                       if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cores": os.cpu_count(), "load_avg_1_5_15": [round(x, 2) for x in os.getloadavg()],
            "cpu": cpu, "python": platform.python_version(), "numpy": np.__version__,
            "gymnasium": gymnasium.__version__}


def steps_per_second(envs, actions: np.ndarray, seconds: float, repeat: int) -> list[float]:
    """Env steps/s of ``envs`` over ``repeat`` stretches of at least ``seconds`` s each."""
    envs.reset(seed=0)
    n, rates = envs.num_envs, []
    for _ in range(repeat):
        calls, t0 = 0, time.perf_counter()
        while True:
            for a in actions:
                envs.step(a)
            calls += len(actions)
            wall = time.perf_counter() - t0
            if wall >= seconds:
                break
        rates.append(calls * n / wall)
    return rates


def effort(x, v, V, x_next, v_next, r, dt):
    """The user-function reward of the comparison (registered as ``bench_effort``)."""
    return -((x_next - r) * (x_next - r)) - 0.1 * (V * V)


REWARD_KINDS: tuple[tuple[str, dict], ...] = (
    ("built-in sparse", {"reward": "sparse"}),
    ("expression", {"reward": "expr:-(x_next - r)**2 - 0.1*V**2"}),
    ("user function", {"reward": "bench_effort"}),
    ("built-in + potential", {"reward": "sparse", "potential": "-abs(x - r)"}),
    ("expression + potential", {"reward": "expr:exp(-(x_next - r)**2)",
                                "potential": "-(x - r)**2 / 10"}),
)
"""The rewards compared at ``--reward-envs`` sub-environments."""


def reward_kinds(n: int, integrator: str, seconds: float, repeat: int) -> list[dict]:
    """Env steps/s of the native vector env for every :data:`REWARD_KINDS` entry, at ``n``."""
    import gymnasium as gym

    import cartpos
    from cartpos.rewards import register_reward

    register_reward("bench_effort", effort)
    rng = np.random.default_rng(np.random.SeedSequence(1))
    actions = rng.integers(0, 11, size=(16, n))
    rows = []
    for label, kw in REWARD_KINDS:
        envs = gym.make_vec(cartpos.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                            integrator=integrator, **kw)
        envs.reset(seed=0)
        for a in actions[:2]:  # compile (or load) the evaluators before timing
            envs.step(a)
        rows.append({"kind": label, **kw,
                     "steps_per_s": max(steps_per_second(envs, actions, seconds, repeat))})
        envs.close()
    for row in rows:
        row["ratio_to_builtin"] = row["steps_per_s"] / rows[0]["steps_per_s"]
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=1.0, help="length of one timed stretch")
    p.add_argument("--repeat", type=int, default=3, help="timed stretches per figure (best)")
    p.add_argument("--reward", default="sparse")
    p.add_argument("--integrator", default="euler")
    p.add_argument("--sizes", default=",".join(map(str, SIZES)), help="comma list of N")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--reward-envs", type=int, default=4096,
                   help="sub-environments of the reward-kind comparison (0: skip it)")
    args = p.parse_args(argv)

    import gymnasium as gym

    import cartpos

    kwargs = {"reward": args.reward, "integrator": args.integrator}
    rng = np.random.default_rng(np.random.SeedSequence(0))
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        actions = rng.integers(0, 11, size=(16, n))
        out = {"num_envs": n}
        for mode in ("vector_entry_point", "sync"):
            t0 = time.perf_counter()
            envs = gym.make_vec(cartpos.ENV_ID, num_envs=n, vectorization_mode=mode, **kwargs)
            build = time.perf_counter() - t0
            rates = steps_per_second(envs, actions, args.seconds, args.repeat)
            envs.close()
            out[mode] = {"steps_per_s": max(rates), "all": rates, "build_s": build}
        out["speedup"] = out["vector_entry_point"]["steps_per_s"] / out["sync"]["steps_per_s"]
        rows.append(out)
        if not args.json:
            print(f"N={n:5d}  native {out['vector_entry_point']['steps_per_s'] / 1e6:8.2f} M/s"
                  f"  sync {out['sync']['steps_per_s'] / 1e6:7.3f} M/s"
                  f"  speedup {out['speedup']:7.1f}x", flush=True)
    kinds = []
    if args.reward_envs > 0:
        kinds = reward_kinds(args.reward_envs, args.integrator, args.seconds, args.repeat)
        if not args.json:
            for row in kinds:
                print(f"N={args.reward_envs:5d}  {row['kind']:<24s} "
                      f"{row['steps_per_s'] / 1e6:8.2f} M/s  {row['ratio_to_builtin']:5.2f}x "
                      "the built-in", flush=True)
    info = {"machine": machine(), "kwargs": kwargs, "seconds": args.seconds,
            "repeat": args.repeat, "rows": rows, "reward_kinds": kinds}
    if args.json:
        json.dump(info, sys.stdout, indent=2)
        print()
    else:
        m = info["machine"]
        print(f"machine: {m['cores']} cores, load {m['load_avg_1_5_15']} (after the run), "
              f"{m['cpu']}; Python {m['python']}, NumPy {m['numpy']}, "
              f"Gymnasium {m['gymnasium']}; {kwargs}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

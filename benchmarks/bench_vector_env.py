"""Env steps per second of the native vector env, per kind of reward and start, beside CartPole.

Run ``python benchmarks/bench_vector_env.py [--seconds S] [--repeat K] [--sizes 1,64,4096]
[--json benchmarks/vector_env.json] [--note TEXT]``.

In this one run, at each N of ``--sizes``, every case below is built by
``gymnasium.make_vec(..., num_envs=N, vectorization_mode="vector_entry_point")`` and stepped
with pre-drawn uniformly random discrete actions (episodes end at the spec's 50 steps or off
the track, and autoreset, as in training):

* ``cartpos/CartPositionVel-v0`` (``euler``) with the built-in R3 (``sparse``) from the fixed
  start, and from random starts (``x0_range=(-10, 20)``; and with ``v0_range`` too);
* the same with a reward expression, and with the built-in shaped by a potential;
* ``CartPole-v1``'s own native vector env (and gymnax's CartPole if it is installed; it is
  never installed for this);
* with ``--sync``, also ``SyncVectorEnv`` of the single cart env (the built-in, fixed start).

The cases are timed in turns (``--repeat`` rounds, each a stretch of about ``--seconds`` s
per case), so a change in the machine's load hits them alike; a figure is env steps (``N``
per ``step`` call) per CPU-second of this process (user + system: on a shared machine the
time the process waits for a core does not count), the best of the rounds, with the same per
second of wall time beside it. Ratios are to the built-in from the fixed start at the same N,
per CPU-second (the wall ratios are in the record too). ``--json PATH`` writes the
record (value: random starts over fixed starts at the largest N; the command, commit, date,
cores and load average at the start and the end) that ``docs/generate.py`` renders into
docs/benchmarks.md, and beside it the benchmark record ``benchmarks/records/vector-env.json``
(:mod:`records`: the ratio and the env steps per CPU-second of the fixed starts at the
largest N, with the measured code).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import os
import platform
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import records

MEASURES = ("src/cartpos/envs", "src/cartpos/core/dynamics.py", "src/cartpos/core/pcg64.py",
            "src/cartpos/rewards")
"""The code the figures depend on (a change to it makes the record stale)."""

SIZES = (1, 64, 4096)

CART_ID = "cartpos/CartPositionVel-v0"

CASES: tuple[tuple[str, str, dict], ...] = (
    ("built-in", "fixed", {"reward": "sparse"}),
    ("built-in", "random x0", {"reward": "sparse", "x0_range": (-10.0, 20.0)}),
    ("built-in", "random x0, v0", {"reward": "sparse", "x0_range": (-10.0, 20.0),
                                   "v0_range": (-2.0, 2.0)}),
    ("expression", "fixed", {"reward": "expr:-(x_next - r)**2 - 0.1*V**2"}),
    ("potential", "fixed", {"reward": "sparse", "potential": "-abs(x - r)", "gamma": 0.9}),
)
"""``(reward kind, start, make_vec keyword arguments)`` of the cart cases."""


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
    return {"cores": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "numpy": np.__version__, "gymnasium": gymnasium.__version__}


def load() -> list[float]:
    """The 1, 5 and 15 minute load averages."""
    return [round(x, 2) for x in os.getloadavg()]


def commit() -> str:
    """This checkout's commit (``-dirty`` if the tree has changes), or ``unknown``."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, check=True, capture_output=True,
                               text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


class Case:
    """One vector env under test, with its pre-drawn actions."""

    def __init__(self, label: dict, envs, actions: np.ndarray) -> None:
        self.label, self.envs, self.actions = label, envs, actions
        self.wall: list[float] = []
        self.cpu: list[float] = []
        envs.reset(seed=0)
        for a in actions[:2]:  # anything lazy happens now, not in the timed stretches
            envs.step(a)

    def stretch(self, seconds: float) -> None:
        """Step for at least ``seconds`` s; record env steps per wall and per CPU second."""
        calls, t0, c0 = 0, time.perf_counter(), time.process_time()
        while True:  # time checked after every call: a slow env stops on time too
            self.envs.step(self.actions[calls % len(self.actions)])
            calls += 1
            wall = time.perf_counter() - t0
            if wall >= seconds:
                break
        cpu = time.process_time() - c0
        n = self.actions.shape[1]
        self.wall.append(calls * n / wall)
        self.cpu.append(calls * n / max(cpu, 1e-9))

    def row(self) -> dict:
        return {**self.label, "steps_per_s": max(self.wall), "cpu_steps_per_s": max(self.cpu),
                "all_steps_per_s": self.wall}


def cases_at(n: int, sync: bool, rng: np.random.Generator) -> list[Case]:
    """Every case at ``n`` sub-environments (built now: compiles happen at make)."""
    import gymnasium as gym

    import cartpos  # noqa: F401 - registers the cart ids

    cart_actions = rng.integers(0, 11, size=(64, n))
    out = []
    for kind, start, kw in CASES:
        envs = gym.make_vec(CART_ID, num_envs=n, vectorization_mode="vector_entry_point",
                            integrator="euler", **kw)
        out.append(Case({"env": CART_ID, "mode": "native", "reward": kind, "start": start,
                         "kwargs": {k: list(v) if isinstance(v, tuple) else v
                                    for k, v in kw.items()}, "num_envs": n},
                        envs, cart_actions))
    if sync:
        envs = gym.make_vec(CART_ID, num_envs=n, vectorization_mode="sync", integrator="euler")
        out.append(Case({"env": CART_ID, "mode": "sync", "reward": "built-in",
                         "start": "fixed", "kwargs": {"reward": "sparse"}, "num_envs": n},
                        envs, cart_actions))
    pole = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    out.append(Case({"env": "CartPole-v1", "mode": "native", "reward": "CartPole's",
                     "start": "CartPole's", "kwargs": {}, "num_envs": n},
                    pole, rng.integers(0, 2, size=(64, n))))
    return out


def gymnax_status() -> str:
    """Whether gymnax is importable here (it is measured only if it already is)."""
    return "installed" if importlib.util.find_spec("gymnax") else "not installed"


def gymnax_case(n: int, seconds: float, repeat: int) -> dict | None:
    """gymnax's CartPole-v1 under ``jax.vmap`` + ``jit``, if gymnax is installed."""
    if importlib.util.find_spec("gymnax") is None:
        return None
    import gymnax
    import jax

    env, params = gymnax.make("CartPole-v1")
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
    reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    _, state = reset(keys, params)
    actions = jax.numpy.asarray(np.random.default_rng(0).integers(0, 2, size=(64, n)))
    _, state, *_ = step(keys, state, actions[0], params)
    rates, cpu = [], []
    for _ in range(repeat):
        calls, t0, c0 = 0, time.perf_counter(), time.process_time()
        while time.perf_counter() - t0 < seconds:
            for a in actions:
                _, state, *_ = step(keys, state, a, params)
            jax.block_until_ready(state)
            calls += len(actions)
        rates.append(calls * n / (time.perf_counter() - t0))
        cpu.append(calls * n / max(time.process_time() - c0, 1e-9))
    return {"env": "gymnax CartPole-v1", "mode": "vmap+jit", "reward": "CartPole's",
            "start": "CartPole's", "kwargs": {}, "num_envs": n, "steps_per_s": max(rates),
            "cpu_steps_per_s": max(cpu), "all_steps_per_s": rates}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=0.5, help="length of one timed stretch")
    p.add_argument("--repeat", type=int, default=3, help="rounds of stretches (best counts)")
    p.add_argument("--sizes", default=",".join(map(str, SIZES)), help="comma list of N")
    p.add_argument("--sync", action="store_true",
                   help="also SyncVectorEnv of the single env (slow to build at large N)")
    p.add_argument("--json", type=Path, default=None, metavar="PATH",
                   help="write the record here (e.g. benchmarks/vector_env.json)")
    p.add_argument("--note", default="", help="a note kept in the record (e.g. the load)")
    args = p.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    rec = records.Record("vector-env", measures=MEASURES, note=args.note or None)
    start_load = load()
    started = datetime.datetime.now(datetime.UTC)
    rng = np.random.default_rng(np.random.SeedSequence(0))
    rows = []
    for n in sizes:
        cases = cases_at(n, args.sync, rng)
        for _ in range(args.repeat):  # in turns: a change of load hits every case alike
            for case in cases:
                case.stretch(args.seconds)
        got = [c.row() for c in cases]
        base = next(r for r in got if r["env"] == CART_ID and r["mode"] == "native"
                    and r["start"] == "fixed" and r["reward"] == "built-in")
        extra = gymnax_case(n, args.seconds, args.repeat)
        got += [extra] if extra else []
        for r in got:
            r["ratio_to_fixed_builtin"] = r["cpu_steps_per_s"] / base["cpu_steps_per_s"]
            r["wall_ratio_to_fixed_builtin"] = r["steps_per_s"] / base["steps_per_s"]
            print(f"N={n:5d}  {r['env']:<28s} {r['mode']:<8s} {r['reward']:<11s} "
                  f"{r['start']:<14s} {r['cpu_steps_per_s'] / 1e6:8.3f} M/CPU-s "
                  f"({r['ratio_to_fixed_builtin']:4.2f}x)  wall {r['steps_per_s'] / 1e6:8.3f} "
                  f"M/s ({r['wall_ratio_to_fixed_builtin']:4.2f}x)", flush=True)
        for c in cases:
            c.envs.close()
        rows += got
    big = max(sizes)
    at_big = [r for r in rows if r["num_envs"] == big and r["env"] == CART_ID
              and r["mode"] == "native" and r["reward"] == "built-in"]
    fixed = next(r for r in at_big if r["start"] == "fixed")["cpu_steps_per_s"]
    random_x0 = next(r for r in at_big if r["start"] == "random x0")["cpu_steps_per_s"]
    command = shlex.join(["python", "benchmarks/bench_vector_env.py",
                          *(argv if argv is not None else sys.argv[1:])])
    record = {
        "value": random_x0 / fixed,
        "unit": f"random starts (x0_range) / fixed starts, env steps per CPU-second, N = {big}",
        "command": command, "commit": commit(),
        "date": started.strftime("%Y-%m-%d %H:%M UTC"), "cores": os.cpu_count(),
        "load_start": start_load, "load_end": load(), "note": args.note,
        "seconds": args.seconds, "repeat": args.repeat, "sizes": sizes,
        "gymnax": gymnax_status(), "machine": machine(), "rows": rows,
    }
    print(f"random starts / fixed starts at N = {big}: {record['value']:.2f}x; "
          f"{record['cores']} cores, load {start_load} at the start, {record['load_end']} "
          f"at the end; gymnax {record['gymnax']}")
    if args.json is not None:
        from cartpos.infra.io import write_json

        write_json(args.json, record)
        print(f"wrote {args.json}")
        rec.command = command
        rec.figure("random_over_fixed", record["value"], "x",
                   f"random starts over fixed starts, env steps per CPU-second, N = {big}")
        for r in rows:
            if r["num_envs"] == big and r["mode"] == "native" and r["start"] in (
                    "fixed", "CartPole's"):
                key = re.sub(r"\W+", "_", f"{r['env']}_{r['reward']}_{big}").lower()
                rec.figure(key, r["cpu_steps_per_s"] / 1e6, "M steps/CPU-s",
                           f"{r['env']}, {r['reward']} reward, fixed start: env steps per "
                           f"CPU-second at N = {big}")
        print(f"wrote {rec.write(records.RECORDS / 'vector-env.json', record)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

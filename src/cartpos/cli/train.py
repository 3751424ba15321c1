"""``cartpos train``: train tabular Q-learning with the paper's protocol.

One run (``--seed N``) or many (``--seeds A:B``, the seeds ``A .. B-1``) in one call. The
compiled engine (``--engine fast``, the default for built-in rewards) gives results identical
to the plain-Python reference (``--engine reference``), to the bit.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import pandas as pd
from tqdm import tqdm

from cartpos.agents.deep.cli import add_deep_args
from cartpos.cli.common import add_agent_args, add_cart_args, config_from_args, print_json
from cartpos.config import TrainConfig
from cartpos.errors import ConfigError
from cartpos.experiment import ENGINES, run_record, save_run, train
from cartpos.io import check_writable_dir, output_dir, write_csv, write_json
from cartpos.metrics import converged_after, trajectory_metrics
from cartpos.rewards import reward_code


def add_parser(sub) -> None:
    """Register the ``train`` subcommand."""
    p = sub.add_parser("train", help="train a Q-learning agent (the paper's protocol)",
                       description=__doc__)
    add_cart_args(p, integrator="paper-code")
    add_agent_args(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--seed", type=int, default=None, help="root seed, >= 0 (0)")
    g.add_argument("--seeds", default=None, metavar="A:B",
                   help="train the seeds A, A+1, ..., B-1 in one call")
    p.add_argument("--engine", default=None,
                   help=f"one of {', '.join(ENGINES)} (default fast; reference for a "
                        "user reward)")
    p.add_argument("--out", default=None,
                   help="folder for run.json, qtable.npz, CSVs (with --seeds: runs.json, "
                        "learning_curves.csv, greedy.csv)")
    p.add_argument("--json", action="store_true", help="print the run record on stdout")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_deep_args(p)  # --agent, --timesteps, --n-envs (cartpos.agents.deep.cli)
    p.set_defaults(func=run)


def parse_seeds(spec: str) -> range:
    """Parse ``"A:B"`` into ``range(A, B)`` (``0 <= A < B``)."""
    parts = spec.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = int(parts[0]), int(parts[1])
    except ValueError:
        raise ConfigError(f"--seeds must be A:B (integers, B exclusive), got {spec!r}") from None
    if lo < 0 or hi <= lo:
        raise ConfigError(f"--seeds A:B needs 0 <= A < B, got {spec!r}")
    return range(lo, hi)


def choose_engine(engine: str | None, config: TrainConfig) -> str:
    """The engine to use: the one asked for, else fast (reference for a user reward)."""
    if engine is None:
        return "fast" if reward_code(config.reward) >= 0 else "reference"
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine {engine!r}; allowed: "
                          f"{', '.join(repr(e) for e in ENGINES)}")
    return engine


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos train``."""
    if getattr(args, "agent", "tabular") != "tabular":  # deep agents: cartpos.agents.deep
        from cartpos.agents.deep import run_cli

        return run_cli(args)
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    seeds = parse_seeds(args.seeds) if args.seeds is not None else None
    first = seeds[0] if seeds is not None else (args.seed or 0)
    config = config_from_args(args, first)
    engine = choose_engine(args.engine, config)
    if args.out is not None:
        check_writable_dir(args.out)
    if not args.out and not args.json:
        raise ConfigError("nothing to do: give --out DIR and/or --json")
    if seeds is not None:
        return run_seeds(args, config, seeds, engine)
    bar = tqdm(total=config.samples, desc="training", unit="sample", file=sys.stderr,
               delay=0.5, disable=args.no_progress)
    try:
        result = train(config, engine=engine, progress=lambda k: bar.update(k - bar.n))
    finally:
        bar.close()
    record = run_record(result)
    if args.out:
        save_run(result, args.out, record)
    if args.json:
        print_json(record)
    else:
        m = record["greedy"]["metrics"]
        sys.stderr.write(
            f"trained {config.reward} / {config.integrator} seed {config.seed}: "
            f"{result.total_steps} steps, final average reward {result.learning_curve[-1]:.6g}, "
            f"greedy total {m['total_reward']:.6g}; wrote {args.out}\n"
        )
    return 0


# ---------------------------------------------------------------------- many seeds
def _train_seeds(configs: list[TrainConfig], engine: str, show: bool) -> dict:
    """Train every config; return per-run arrays (the fields the records are built from)."""
    t0 = time.perf_counter()
    bar = tqdm(total=len(configs), desc="training", unit="run", file=sys.stderr, delay=0.5,
               disable=not show)
    try:
        if engine == "fast":
            from cartpos.engine import train_batch

            b = train_batch(configs, progress=lambda k: bar.update(k - bar.n))
            curves = b.learning_curves
            greedy = [b.greedy_rollout(i) for i in range(len(configs))]
            steps, states = b.total_steps.tolist(), b.n_states.tolist()
        else:
            curves, greedy, steps, states = [], [], [], []
            for c in configs:
                r = train(c, engine="reference")
                curves.append(r.learning_curve)
                greedy.append(r.greedy)
                steps.append(int(r.total_steps))
                states.append(int(r.q.shape[0]))
                bar.update(1)
            curves = np.array(curves)
    finally:
        bar.close()
    return {"curves": np.asarray(curves), "greedy": greedy, "steps": steps, "states": states,
            "elapsed_s": time.perf_counter() - t0}


def seeds_record(config: TrainConfig, seeds: range, engine: str, res: dict) -> dict:
    """The ``--seeds`` record (without ``elapsed_s``): base config, seeds and per-run data."""
    base = config.to_dict()
    base.pop("seed")
    metrics = [
        trajectory_metrics(g.positions, config.target, g.dt, voltages=g.voltages,
                           velocities=g.velocities, rewards=g.rewards, terminated=g.terminated)
        for g in res["greedy"]
    ]
    return {
        "config": base,
        "engine": engine,
        "seeds": list(seeds),
        "runs": len(seeds),
        "total_steps": int(sum(res["steps"])),
        "run_total_steps": [int(s) for s in res["steps"]],
        "n_states": [int(s) for s in res["states"]],
        "learning_curves": res["curves"].tolist(),
        "converged_after": [converged_after(c) for c in res["curves"]],
        "greedy_metrics": metrics,
    }


def _curves_frame(seeds: range, curves: np.ndarray) -> pd.DataFrame:
    n_runs, n_samples = curves.shape
    return pd.DataFrame({
        "seed": np.repeat(np.asarray(seeds, dtype=np.int64), n_samples),
        "sample": np.tile(np.arange(1, n_samples + 1, dtype=np.int32), n_runs),
        "average_reward": curves.reshape(-1),
    })


def _greedy_frame(seeds: range, greedy: list) -> pd.DataFrame:
    rows = []
    for seed, g in zip(seeds, greedy, strict=True):
        n = g.positions.size
        rows.append(pd.DataFrame({
            "seed": np.full(n, seed, dtype=np.int64),
            "step": np.arange(n, dtype=np.int32),
            "position": g.positions,
            "velocity": g.velocities,
            "voltage": np.append(g.voltages, np.nan),
            "reward": np.append(g.rewards, np.nan),
        }))
    return pd.concat(rows, ignore_index=True)


def run_seeds(args: argparse.Namespace, config: TrainConfig, seeds: range, engine: str) -> int:
    """Train ``config`` for every seed of ``seeds`` and report or save the batch."""
    configs = [config.replace(seed=s) for s in seeds]
    res = _train_seeds(configs, engine, show=not args.no_progress)
    record = seeds_record(config, seeds, engine, res)
    if args.out:
        with output_dir(args.out) as stage:
            write_json(stage / "runs.json", record)
            write_csv(stage / "learning_curves.csv", _curves_frame(seeds, res["curves"]))
            write_csv(stage / "greedy.csv", _greedy_frame(seeds, res["greedy"]))
    if args.json:
        print_json({**record, "elapsed_s": res["elapsed_s"]})
    else:
        rate = record["total_steps"] / max(res["elapsed_s"], 1e-12)
        sys.stderr.write(
            f"trained {config.reward} / {config.integrator} seeds {seeds.start}:{seeds.stop} "
            f"({len(seeds)} runs, engine {engine}): {record['total_steps']} steps in "
            f"{res['elapsed_s']:.3g} s ({rate:.3g} steps/s); wrote {args.out}\n"
        )
    return 0

"""``cartpos train``: train tabular Q-learning with the paper's protocol."""

from __future__ import annotations

import argparse
import sys

from tqdm import tqdm

from cartpos.cli.common import add_agent_args, add_cart_args, config_from_args, print_json
from cartpos.errors import ConfigError
from cartpos.experiment import ENGINES, run_record, save_run, train
from cartpos.io import check_writable_dir


def add_parser(sub) -> None:
    """Register the ``train`` subcommand."""
    p = sub.add_parser("train", help="train a Q-learning agent (the paper's protocol)",
                       description=__doc__)
    add_cart_args(p, integrator="paper-code")
    add_agent_args(p)
    p.add_argument("--seed", type=int, default=0, help="root seed, >= 0 (0)")
    p.add_argument("--engine", default="reference", help=f"one of {', '.join(ENGINES)}")
    p.add_argument("--out", default=None, help="folder for run.json, qtable.npz, CSVs")
    p.add_argument("--json", action="store_true", help="print the run record on stdout")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos train``."""
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    config = config_from_args(args, args.seed)
    if args.out is not None:
        check_writable_dir(args.out)
    if not args.out and not args.json:
        raise ConfigError("nothing to do: give --out DIR and/or --json")
    bar = tqdm(total=config.samples, desc="training", unit="sample", file=sys.stderr,
               delay=0.5, disable=args.no_progress)
    try:
        result = train(config, engine=args.engine, progress=lambda k: bar.update(k - bar.n))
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

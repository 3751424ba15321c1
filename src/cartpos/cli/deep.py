"""``cartpos train --agent dqn|ppo|sac|td3``: the deep agents' command-line path."""

from __future__ import annotations

import argparse

from cartpos.core.dynamics import CART_FIELDS
from cartpos.deep.config import ALGO_DEFAULTS, ALGOS, DeepConfig
from cartpos.errors import ConfigError, check_choice


def add_deep_args(p: argparse.ArgumentParser) -> None:
    """Add ``--agent``, ``--timesteps`` and ``--n-envs`` to the ``cartpos train`` parser."""
    budgets = ", ".join(f"{a} {d['total_timesteps']}" for a, d in ALGO_DEFAULTS.items())
    p.add_argument("--agent", default="tabular",
                   help=f"tabular (the paper's), or {', '.join(ALGOS)} (needs cartpos[deep])")
    p.add_argument("--timesteps", type=int, default=None,
                   help=f"deep agents: training budget in env steps ({budgets})")
    p.add_argument("--n-envs", type=int, default=None,
                   help="deep agents: environments stepped together in the native vector env "
                        "(ppo 8, others 1)")


def deep_config_from_args(args, seed: int = 0) -> DeepConfig:
    """The :class:`DeepConfig` named by ``cartpos train`` arguments (``--agent`` != tabular).

    Uses ``--reward``, ``--integrator``, the cart arguments, ``--observation``,
    ``--voltages``, ``--steps`` (the horizon), ``--gamma``, ``--timesteps`` and ``--n-envs``
    (each algorithm's defaults where not given), with ``seed``; the tabular-only arguments
    (``--lr``, ``--schedule``, ``--state``, ...) are refused by ``cartpos train`` when given a
    value other than their default (:func:`cartpos.cli.train.check_tabular_only`).
    """
    from cartpos.cli.common import voltages_option

    given = {"total_timesteps": getattr(args, "timesteps", None),
             "n_envs": getattr(args, "n_envs", None)}
    return DeepConfig.for_algo(
        args.agent, reward=args.reward, integrator=args.integrator, horizon=args.steps,
        observation=args.observation, voltages=voltages_option("--voltages", args.voltages),
        gamma=args.gamma, seed=seed, **{k: v for k, v in given.items() if v is not None},
        **{f: getattr(args, f) for f in CART_FIELDS},
    )


def run_cli(args) -> int:
    """``cartpos train --agent dqn|ppo|sac|td3``: train, then print/save the run record.

    ``cartpos train`` has checked the arguments every agent shares first
    (:func:`cartpos.cli.train.check_args`); results go to stdout.
    """
    import contextlib
    import sys

    from cartpos.cli.common import out_option, print_json
    from cartpos.cli.human_text import physics_words
    from cartpos.infra.io import claim_output, output_dir, write_json
    from cartpos.rewards import reward_label

    check_choice("agent", args.agent, ("tabular", *ALGOS))
    if getattr(args, "seeds", None) is not None:
        raise ConfigError(f"--seeds is for the tabular agent; run --agent {args.agent} "
                          "once per --seed")
    seed = 0 if args.seed is None else args.seed
    config = deep_config_from_args(args, seed)
    out = out_option(args.out)
    with claim_output(out, ("run.json",), force=getattr(args, "force", False)) \
            if out is not None else contextlib.nullcontext():
        from cartpos.deep.agent import train_deep

        result = train_deep(config)
        record = {"integrator": config.integrator, **result.record()}
        if out is not None:
            with output_dir(out) as stage:
                write_json(stage / "run.json", record)
    if args.json:
        print_json(record)
    else:
        m = record["greedy"]["metrics"]
        settle = "never" if m["settle_step"] is None else f"step {m['settle_step']}"
        sys.stdout.write(
            f"trained {config.algo} on {reward_label(config.reward)} "
            f"{physics_words(config.integrator, config.dt)}, observation {config.observation}, "
            f"seed {config.seed} ({config.n_envs} env(s)): "
            f"{config.total_timesteps} steps in {result.elapsed_s:.1f} s, greedy total reward "
            f"{m['total_reward']:.6g}, settles within 1 m of r: {settle}"
            + (f"; wrote {args.out}" if out is not None else "") + "\n"
        )
    return 0

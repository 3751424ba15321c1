"""``cartpos optimal``: the best achievable on the task (minimum times, best total rewards)."""

from __future__ import annotations

import argparse

from cartpos.cli.common import add_cart_args, cart_from_args, print_json
from cartpos.config import parse_voltages
from cartpos.errors import ConfigError


def add_parser(sub) -> None:
    """Register the ``optimal`` subcommand."""
    p = sub.add_parser("optimal", help="the exact optimum of the task (min time, best reward)",
                       description=__doc__)
    add_cart_args(p, integrator="euler")
    p.add_argument("--voltages", default="-5:5:1",
                   help="voltage set: LO:HI:STEP, step:S or a comma list (-5:5:1)")
    p.add_argument("--steps", type=int, default=50, help="horizon, steps (50)")
    p.add_argument("--no-continuous", action="store_true",
                   help="skip the continuous-voltage bounds")
    p.add_argument("--no-timings", action="store_true",
                   help="leave out wall times (fully deterministic output)")
    p.add_argument("--json", action="store_true", help="print the whole summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos optimal``."""
    from cartpos.optimal import optimum_summary

    if args.steps < 1:
        raise ConfigError(f"--steps must be >= 1, got {args.steps}")
    params = cart_from_args(args)
    volts = parse_voltages(args.voltages)
    out = optimum_summary(params, args.integrator, volts, args.steps,
                          continuous=not args.no_continuous, timings=not args.no_timings)
    if args.json:
        print_json(out)
        return 0
    mt, br = out["min_time_steps"], out["best_total_reward"]
    print(f"optimum, {args.integrator}, dt {params.dt} s, {len(out['voltages'])} voltages, "
          f"{args.steps} steps")
    print(f"  min time (steps): +-0.1 m {mt['0.1']}, +-1 m {mt['1']}, rest {mt['rest']}")
    print("  best total reward: " + ", ".join(f"{k} {v:.6g}" for k, v in br.items()))
    if "continuous" in out:
        c = out["continuous"]
        print(f"  continuous voltages: min time {c['min_time_steps']}, best reward bound "
              f"{c['best_total_reward']}")
    if "timings_s" in out:
        print(f"  computed in {out['timings_s']['total']:.2f} s")
    return 0

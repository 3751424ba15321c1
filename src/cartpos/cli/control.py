"""``cartpos control``: roll a classical controller on the cart."""

from __future__ import annotations

import argparse

from cartpos.cli.common import add_cart_args, cart_from_args, print_json
from cartpos.config import parse_voltages
from cartpos.control import PController
from cartpos.errors import ConfigError, check_choice
from cartpos.metrics import rollout_metrics
from cartpos.rollout import rollout

CONTROLLERS: dict[str, object] = {}
"""Extra controller factories ``name -> f(args, params)`` registered by other modules."""


def add_parser(sub) -> None:
    """Register the ``control`` subcommand."""
    p = sub.add_parser("control", help="run a classical controller", description=__doc__)
    add_cart_args(p, integrator="euler")
    p.add_argument("--controller", default="p", help="p (the paper's), pd or lqr")
    p.add_argument("--kp", type=float, default=0.2, help="proportional gain, V/m (0.2)")
    p.add_argument("--kd", type=float, default=None, help="derivative gain, V s/m (pd)")
    p.add_argument("--clip", type=float, default=None, help="saturate |V| <= CLIP volts")
    p.add_argument("--round-to", default=None,
                   help="round V to a voltage set (LO:HI:STEP, step:S or comma list)")
    p.add_argument("--steps", type=int, default=50, help="horizon, steps (50)")
    p.add_argument("--band", type=float, default=1.0, help="settling band, m (1)")
    p.add_argument("--reward", default=None, help="also score with this reward")
    p.add_argument("--json", action="store_true", help="print positions, voltages, metrics")
    p.set_defaults(func=run)


def build_controller(args: argparse.Namespace, params):
    """The controller named by ``--controller``."""
    names = ("p", *CONTROLLERS)
    check_choice("controller", args.controller, names)
    levels = parse_voltages(args.round_to) if args.round_to else None
    if args.controller == "p":
        return PController(args.kp, params.target, clip=args.clip, levels=levels)
    return CONTROLLERS[args.controller](args, params)


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos control``."""
    if args.steps < 1:
        raise ConfigError(f"--steps must be >= 1, got {args.steps}")
    params = cart_from_args(args)
    ctrl = build_controller(args, params)
    ro = rollout(ctrl, params, args.integrator, args.steps, reward=args.reward,
                 stop_out_of_bounds=False)
    metrics = rollout_metrics(ro, params.target, band=args.band)
    if not args.reward:
        metrics["total_reward"] = None
    out = {"controller": args.controller, "integrator": args.integrator,
           "params": params.to_dict(), "positions": ro.positions.tolist(),
           "velocities": ro.velocities.tolist(), "voltages": ro.voltages.tolist(),
           "metrics": metrics}
    if args.json:
        print_json(out)
    else:
        print(f"{args.controller} controller, {args.integrator}: settle_step "
              f"{metrics['settle_step']} (paper's count {metrics['settle_step_paper']}), "
              f"steady_start {metrics['steady_start']}, final x {ro.positions[-1]:.6g} m")
    return 0

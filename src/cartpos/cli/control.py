"""``cartpos control``: roll a classical controller on the cart."""

from __future__ import annotations

import argparse

from cartpos.cli.common import add_cart_args, cart_from_args, print_json
from cartpos.config import parse_voltages
from cartpos.control import DEFAULT_CLIP, PController, PDController, lqr_default, pd_default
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
    p.add_argument("--kp", type=float, default=None,
                   help="proportional gain, V/m (p: 0.2; pd: with --kd, else default tuning)")
    p.add_argument("--kd", type=float, default=None,
                   help="derivative gain, V s/m (pd; with --kp overrides the default tuning)")
    p.add_argument("--q-x", type=float, default=None, help="LQR position weight, 1/m^2 (1)")
    p.add_argument("--q-v", type=float, default=None, help="LQR velocity weight, s^2/m^2 (0)")
    p.add_argument("--r", type=float, default=None, help="LQR voltage weight, 1/V^2 (0.04)")
    p.add_argument("--clip", type=float, default=None,
                   help="saturate |V| <= CLIP volts (p: none; pd, lqr: 5)")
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
        kp = 0.2 if args.kp is None else args.kp
        return PController(kp, params.target, clip=args.clip, levels=levels)
    return CONTROLLERS[args.controller](args, params)


def _pd(args: argparse.Namespace, params):
    """PD: ``--kp`` and ``--kd`` if both given, else the default pole placement."""
    clip = DEFAULT_CLIP if args.clip is None else args.clip
    levels = parse_voltages(args.round_to) if args.round_to else None
    if (args.kp is None) != (args.kd is None):
        raise ConfigError("pd needs both --kp and --kd, or neither (default tuning)")
    if args.kp is not None:
        return PDController(args.kp, args.kd, params.target, clip=clip, levels=levels)
    return pd_default(params, args.integrator, clip=clip, levels=levels)


def _lqr(args: argparse.Namespace, params):
    """LQR on the integrator's discrete model with ``--q-x``, ``--q-v``, ``--r``."""
    clip = DEFAULT_CLIP if args.clip is None else args.clip
    levels = parse_voltages(args.round_to) if args.round_to else None
    return lqr_default(params, args.integrator, q_x=args.q_x, q_v=args.q_v, r=args.r,
                       clip=clip, levels=levels)


CONTROLLERS["pd"] = _pd
CONTROLLERS["lqr"] = _lqr


def _gains(ctrl) -> dict:
    """The controller's gains and limits, for the JSON record."""
    names = ("kp", "kd", "k_x", "k_v", "clip")
    return {n: getattr(ctrl, n) for n in names if hasattr(ctrl, n)}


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
           "metrics": metrics, "gains": _gains(ctrl)}
    if args.json:
        print_json(out)
    else:
        print(f"{args.controller} controller, {args.integrator}: settle_step "
              f"{metrics['settle_step']} (paper's count {metrics['settle_step_paper']}), "
              f"steady_start {metrics['steady_start']}, final x {ro.positions[-1]:.6g} m")
    return 0

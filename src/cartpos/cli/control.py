"""``cartpos control``: roll a classical controller on the cart."""

from __future__ import annotations

import argparse

from cartpos.analysis.metrics import rollout_metrics
from cartpos.cli.common import (
    USER_CODE_NOTE,
    add_cart_args,
    cart_from_args,
    integrator_option,
    positive_int,
    print_json,
    voltages_option,
)
from cartpos.cli.human_text import describe_rollout, num, physics_words
from cartpos.control.controllers import (
    DEFAULT_CLIP,
    PController,
    PDController,
    lqr_default,
    pd_default,
)
from cartpos.core.dynamics import check_stable
from cartpos.core.validate import as_float
from cartpos.errors import ConfigError, check_choice
from cartpos.infra.resources import check_memory, rollout_memory
from cartpos.learn.trajectory import rollout
from cartpos.rewards import transition_reward

ROUND_TO_MAX = 100_001
"""Most voltages ``--round-to`` takes (a 1e-4 V grid over +-5 V)."""

def add_parser(sub) -> None:
    """Register the ``control`` subcommand."""
    p = sub.add_parser("control", help="run a classical controller", description=__doc__)
    add_cart_args(p)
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
    p.add_argument("--reward", default=None,
                   help=f"also score with this reward (a name or module:function; "
                        f"{USER_CODE_NOTE})")
    p.add_argument("--json", action="store_true", help="print positions, voltages, metrics")
    p.set_defaults(func=run)


def build_controller(args: argparse.Namespace, params):
    """The controller named by ``--controller``; an option it does not take is refused."""
    check_choice("controller", args.controller, tuple(CONTROLLERS))
    takes = CONTROLLER_OPTIONS[args.controller]
    for name in GAIN_OPTIONS:
        value = getattr(args, name)
        if value is not None and name not in takes:
            flag = "--" + name.replace("_", "-")
            raise ConfigError(f"{flag} {value!r} does not apply to controller "
                              f"{args.controller!r}, which takes "
                              f"{', '.join('--' + t.replace('_', '-') for t in takes)}")
    return CONTROLLERS[args.controller](args, params)


def _p(args: argparse.Namespace, params):
    """P, the paper's: ``--kp`` (0.2 V/m), unsaturated unless ``--clip``."""
    kp = 0.2 if args.kp is None else args.kp
    return PController(kp, params.target, clip=args.clip, levels=_levels(args))


def _levels(args: argparse.Namespace) -> tuple[float, ...] | None:
    """The ``--round-to`` voltage set (checked as ``train --voltages`` is), or ``None``."""
    return (None if args.round_to is None else
            voltages_option("--round-to", args.round_to, max_count=ROUND_TO_MAX))


def _pd(args: argparse.Namespace, params):
    """PD: ``--kp`` and ``--kd`` if both given, else the default pole placement."""
    clip = DEFAULT_CLIP if args.clip is None else args.clip
    levels = _levels(args)
    if (args.kp is None) != (args.kd is None):
        raise ConfigError("pd needs both --kp and --kd, or neither (default tuning)")
    if args.kp is not None:
        return PDController(args.kp, args.kd, params.target, clip=clip, levels=levels)
    return pd_default(params, args.integrator, clip=clip, levels=levels)


def _lqr(args: argparse.Namespace, params):
    """LQR on the integrator's discrete model with ``--q-x``, ``--q-v``, ``--r``."""
    clip = DEFAULT_CLIP if args.clip is None else args.clip
    levels = _levels(args)
    return lqr_default(params, args.integrator, q_x=args.q_x, q_v=args.q_v, r=args.r,
                       clip=clip, levels=levels)


CONTROLLERS = {"p": _p, "pd": _pd, "lqr": _lqr}
"""``--controller`` name -> factory ``f(args, params)``."""

GAIN_OPTIONS: tuple[str, ...] = ("kp", "kd", "q_x", "q_v", "r", "clip", "round_to")
"""The controller options of ``cartpos control`` (argparse names)."""

CONTROLLER_OPTIONS: dict[str, tuple[str, ...]] = {
    "p": ("kp", "clip", "round_to"),
    "pd": ("kp", "kd", "clip", "round_to"),
    "lqr": ("q_x", "q_v", "r", "clip", "round_to"),
}
"""The options each controller takes; any other of :data:`GAIN_OPTIONS` is refused."""


def _gains(ctrl) -> dict:
    """The controller's gains and limits, for the JSON record."""
    names = ("kp", "kd", "k_x", "k_v", "clip")
    return {n: getattr(ctrl, n) for n in names if hasattr(ctrl, n)}


def _controller_words(name: str, gains: dict) -> str:
    units = {"kp": "V/m", "kd": "V s/m", "k_x": "V/m", "k_v": "V s/m", "clip": "V"}
    shown = [f"{k.replace('_', ' ')} {num(v, units[k])}" for k, v in gains.items()
             if v is not None]
    return f"{name} controller" + (f" ({', '.join(shown)})" if shown else "")


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos control``: check every argument, then roll the controller."""
    positive_int("--steps", args.steps)
    band = as_float("--band", args.band)
    if band < 0:
        raise ConfigError(f"--band must be >= 0 m, got {args.band!r}")
    params = cart_from_args(args)
    integrator_option(args.integrator)
    check_stable(args.integrator, params)
    ctrl = build_controller(args, params)
    reward = transition_reward(args.reward) if args.reward is not None else None
    check_memory(rollout_memory(args.steps, args.json), f"control --steps {args.steps}",
                 "use fewer steps")
    ro = rollout(ctrl, params, args.integrator, args.steps, reward=reward,
                 stop_out_of_bounds=False)
    metrics = rollout_metrics(ro, params.target, band=band)
    if args.reward is None:
        metrics["total_reward"] = None
    out = {"controller": args.controller, "integrator": args.integrator,
           "params": params.to_dict(), "positions": ro.positions.tolist(),
           "velocities": ro.velocities.tolist(), "voltages": ro.voltages.tolist(),
           "metrics": metrics, "gains": _gains(ctrl)}
    if args.json:
        print_json(out)
    else:
        print(f"{_controller_words(args.controller, out['gains'])} "
              f"{physics_words(args.integrator, params.dt)}, {args.steps:,} steps: "
              f"{describe_rollout(metrics, args.steps, band=band)}; final x "
              f"{num(float(ro.positions[-1]), 'm')}")
    return 0

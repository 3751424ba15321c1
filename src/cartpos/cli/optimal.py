"""``cartpos optimal``: the best achievable on the task (minimum times, best total rewards)."""

from __future__ import annotations

import argparse
from itertools import pairwise

from cartpos.cli.common import (
    add_cart_args,
    cart_from_args,
    integrator_option,
    positive_int,
    print_json,
    voltages_option,
)
from cartpos.cli.human_text import physics_words
from cartpos.core.validate import as_voltages
from cartpos.errors import ConfigError

UNITS = {"quadratic": "m²", "tent": "m", "sparse": "points"}
"""Units of each built-in reward's total."""


VOLTAGES_MAX = 1001
"""Most voltages the optimum's searches take (a 0.01 V grid over +-5 V)."""

STEPS_MAX = 500
"""Longest horizon the optimum's searches take (ten times the paper's 50 steps): their time
grows with the horizon (the exact searches hold the states reachable at every step, the
continuous bounds solve a program of ``steps`` variables), so a longer one is refused at once
rather than left running for hours."""

def add_parser(sub) -> None:
    """Register the ``optimal`` subcommand."""
    p = sub.add_parser("optimal", help="the exact optimum of the task (min time, best reward)",
                       description=__doc__)
    add_cart_args(p)
    p.add_argument("--voltages", default="-5:5:1",
                   help="voltage set: LO:HI:STEP, step:S or a comma list (-5:5:1)")
    p.add_argument("--steps", type=int, default=50,
                   help=f"horizon, steps (50; at most {STEPS_MAX})")
    p.add_argument("--paper-settings", action="store_true",
                   help="score each reward at the paper's dt (R1, R3: 0.2 s; R2: 0.1 s) "
                        "instead of --dt; the minimum times stay at --dt")
    p.add_argument("--no-continuous", action="store_true",
                   help="skip the continuous-voltage bounds")
    p.add_argument("--no-timings", action="store_true",
                   help="leave out wall times (fully deterministic output)")
    p.add_argument("--json", action="store_true", help="print the whole summary as JSON")
    p.set_defaults(func=run)


def _num(x: float) -> str:
    return f"{x:.6g}"


def _voltages(volts: list[float]) -> str:
    steps = {round(b - a, 12) for a, b in pairwise(volts)}
    if len(volts) > 3 and len(steps) == 1:
        return (f"{len(volts)} values, {_num(volts[0])} to {_num(volts[-1])} V in steps of "
                f"{_num(steps.pop())} V")
    return f"{len(volts)} values: " + ", ".join(_num(v) for v in volts) + " V"


def _status(out: dict, item: str, what: str, unit: str) -> str:
    method = out["methods"][item]
    if out["proven"][item]:
        return f"proven ({method})"
    bound = out["bounds"][item]
    if bound is None:
        return f"not proven ({method}; no bound known)"
    return f"not proven ({method}; the optimum is {what} {_num(bound)} {unit})"


def _steps(k: int | None, dt: float, horizon: int) -> str:
    if k is None:
        return f"impossible within {horizon} steps"
    return f"{k} step{'' if k == 1 else 's'} ({_num(k * dt)} s)"


def human(out: dict) -> list[str]:
    """The summary of :func:`cartpos.control.optimal.optimum_summary` as lines of text."""
    s = out["settings"]
    c, dt, n = s["cart"], s["cart"]["dt"], s["steps"]
    lines = [
        f"optimum of the cart task {physics_words(s['integrator'], dt)}, "
        f"horizon {n} steps ({_num(s['horizon_s'])} s)",
        f"  cart: alpha {_num(c['alpha'])} 1/s, beta {_num(c['beta'])} m/(s² V), target "
        f"{_num(c['target'])} m, track [{_num(c['x_min'])}, {_num(c['x_max'])}] m, start at "
        f"{_num(c['x0'])} m with {_num(c['v0'])} m/s",
        f"  voltages: {_voltages(s['voltages'])}",
    ]
    mt = out["min_time_steps"]
    for key, what in (("0.1", "stay within ±0.1 m of the target"),
                      ("1", "stay within ±1 m of the target"),
                      ("rest", "rest exactly at the target (v = 0)")):
        item = f"min_time_{key}"
        lines.append(f"  fewest steps to {what}: {_steps(mt[key], dt, n)}, "
                     f"{_status(out, item, 'at least', 'steps')}")
    for rw, value in out["best_total_reward"].items():
        item = f"best_{rw}"
        at = "" if s["reward_dt"][rw] == dt else f" (at dt {_num(s['reward_dt'][rw])} s)"
        lines.append(f"  best total reward {s['reward_labels'][rw]} {rw}{at}: "
                     f"{_num(value)} {UNITS[rw]}, {_status(out, item, 'at most', UNITS[rw])}")
    if "continuous" in out:
        cont = out["continuous"]
        lo, hi = cont["voltage_range"]
        cmt = cont["min_time_steps"]
        bounds = ", ".join(
            f"{s['reward_labels'][rw]} " + ("none" if b is None else f"{_num(b)} {UNITS[rw]}")
            for rw, b in cont["best_total_reward"].items())
        lines += [
            f"  with any voltage in [{_num(lo)}, {_num(hi)}] V (solver results, not proven):",
            "    fewest steps: " + ", ".join(
                f"{label} {'none' if cmt[key] is None else cmt[key]}"
                for key, label in (("0.1", "±0.1 m"), ("1", "±1 m"), ("rest", "rest"))),
            f"    best total reward at most: {bounds}",
        ]
    if "timings_s" in out:
        lines.append(f"  computed in {out['timings_s']['total']:.2f} s")
    return lines


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos optimal``."""
    from cartpos.control.optimal import optimum_summary

    steps = positive_int("--steps", args.steps)
    if steps > STEPS_MAX:
        raise ConfigError(f"--steps {steps:,}: cartpos optimal searches horizons of at most "
                          f"{STEPS_MAX} steps (the time of its exact searches grows with "
                          "every step of the horizon)")
    integrator_option(args.integrator)
    params = cart_from_args(args)
    volts = as_voltages(voltages_option("--voltages", args.voltages, max_count=VOLTAGES_MAX))
    out = optimum_summary(params, args.integrator, volts, steps,
                          continuous=not args.no_continuous, timings=not args.no_timings,
                          paper_settings=args.paper_settings)
    if args.json:
        print_json({"integrator": args.integrator, **out})
    else:
        print("\n".join(human(out)))
    return 0

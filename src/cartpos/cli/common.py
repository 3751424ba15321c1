"""Arguments shared by several subcommands, and turning them into configs."""

from __future__ import annotations

import argparse
import sys

from cartpos.config import TrainConfig, parse_voltages
from cartpos.dynamics import CART_FIELDS, INTEGRATORS, CartParams
from cartpos.io import dumps
from cartpos.rewards import EXPR_PREFIX


def add_cart_args(p: argparse.ArgumentParser, *, integrator: str = "euler") -> None:
    """Add ``--integrator`` and the cart parameters (defaults: the paper's)."""
    g = p.add_argument_group("cart")
    g.add_argument("--integrator", default=integrator,
                   help=f"one of {', '.join(INTEGRATORS)} (default {integrator})")
    g.add_argument("--alpha", type=float, default=-1.0, help="velocity coefficient, 1/s (-1)")
    g.add_argument("--beta", type=float, default=10.0, help="voltage gain, m/(s^2 V) (10)")
    g.add_argument("--target", type=float, default=10.0, help="target position r, m (10)")
    g.add_argument("--x-min", type=float, default=-10.0, help="lower bound, m (-10)")
    g.add_argument("--x-max", type=float, default=20.0, help="upper bound, m (20)")
    g.add_argument("--dt", type=float, default=0.2, help="time step, s (0.2)")
    g.add_argument("--x0", type=float, default=0.0, help="start position, m (0)")
    g.add_argument("--v0", type=float, default=0.0, help="start velocity, m/s (0)")


def cart_from_args(args: argparse.Namespace) -> CartParams:
    """The :class:`CartParams` named by the cart arguments."""
    return CartParams(**{f: getattr(args, f) for f in CART_FIELDS})


def add_agent_args(p: argparse.ArgumentParser) -> None:
    """Add the Q-learning and protocol arguments (defaults: the paper's)."""
    g = p.add_argument_group("agent and protocol")
    r = g.add_mutually_exclusive_group()
    r.add_argument("--reward", default="sparse",
                   help="quadratic (R1), tent (R2), sparse (R3), expr:EXPR, or module:function "
                        "(f(x_next, r) or f(x, v, V, x_next, v_next, r, dt); importing the "
                        "module runs its code) (sparse)")
    r.add_argument("--reward-expr", dest="reward", type=_expression, default=argparse.SUPPRESS,
                   metavar="EXPR",
                   help="a reward expression over x, v, V, x_next, v_next, r, dt, for example "
                        "'-(x_next - r)**2 - 0.1*V**2' (numbers, + - * / **, abs, min, max, "
                        "comparisons, and/or/not, a if c else b); same as --reward expr:EXPR; "
                        "write --reward-expr=EXPR when EXPR starts with '-' and has no space")
    g.add_argument("--lr", type=float, default=0.05, help="learning rate zeta (0.05)")
    g.add_argument("--gamma", type=float, default=0.9, help="discount (0.9)")
    g.add_argument("--epsilon0", type=float, default=1.0, help="initial epsilon (1)")
    g.add_argument("--schedule", default="lin", help="lin (paper), linear or exponential")
    g.add_argument("--n-train", type=int, default=30000, help="schedule horizon, steps (30000)")
    g.add_argument("--state", default="exact", help="state keying: exact, bins:W or bins:W,WV")
    g.add_argument("--observation", default="position", help="position or position-velocity")
    g.add_argument("--voltages", default="-5:5:1",
                   help="voltage set: LO:HI:STEP, step:S or a comma list (-5:5:1)")
    g.add_argument("--samples", type=int, default=100, help="samples (100)")
    g.add_argument("--rounds", type=int, default=30, help="rounds per sample (30)")
    g.add_argument("--steps", type=int, default=50, help="max steps per round (50)")


def _expression(text: str) -> str:
    """``--reward-expr EXPR`` is ``--reward expr:EXPR`` (checked when the config is built)."""
    return EXPR_PREFIX + text


def config_from_args(args: argparse.Namespace, seed: int) -> TrainConfig:
    """The :class:`TrainConfig` named by the arguments, with ``seed``."""
    return TrainConfig(
        reward=args.reward, integrator=args.integrator, lr=args.lr, gamma=args.gamma,
        epsilon0=args.epsilon0, schedule=args.schedule, n_train=args.n_train, state=args.state,
        observation=args.observation, voltages=parse_voltages(args.voltages),
        samples=args.samples, rounds=args.rounds, steps=args.steps, seed=seed,
        **{f: getattr(args, f) for f in CART_FIELDS},
    )


def print_json(obj) -> None:
    """Print ``obj`` as one deterministic JSON document on stdout."""
    sys.stdout.write(dumps(obj) + "\n")

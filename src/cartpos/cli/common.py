"""Arguments shared by several subcommands, turning them into configs, and their checks.

Every command validates its arguments with the same functions (:func:`voltages_option`,
:func:`positive_int`, :func:`seed_option`, :func:`seeds_option`,
:func:`engine_option`, :func:`integrator_option`, :func:`out_option` and the configs' own
checks), all before any work starts, so one value is accepted or refused alike by ``train``
(every agent), ``control``, ``optimal``, ``reproduce`` and ``study``. The options they share
are added by the ``add_*`` functions here, so they are spelled and explained alike too.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

from cartpos.core import validate
from cartpos.core.dynamics import CART_FIELDS, DEFAULT_INTEGRATOR, INTEGRATORS, CartParams
from cartpos.core.validate import INT_MAX
from cartpos.errors import CartposError, ConfigError, check_choice
from cartpos.infra.io import check_out_path, dumps
from cartpos.learn.single_run import ENGINE_ALIASES, ENGINES, engine_word
from cartpos.learn.train_config import TrainConfig, grid_spec, parse_voltages
from cartpos.rewards import EXPR_PREFIX

USER_CODE_NOTE = ("a module:function reward is imported, which runs that module's code: "
                  "use only modules you trust")
"""Said in ``--help`` wherever a reward may name a module."""


def add_cart_args(p: argparse.ArgumentParser) -> None:
    """Add ``--integrator`` and the cart parameters (defaults: the paper's)."""
    g = p.add_argument_group("cart")
    g.add_argument("--integrator", default=DEFAULT_INTEGRATOR,
                   help=f"one of {', '.join(INTEGRATORS)} (default {DEFAULT_INTEGRATOR}, the "
                        "paper's text; its Q-learning figures need paper-code)")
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
                        "(f(x_next, r) or f(x, v, V, x_next, v_next, r, dt)) (sparse; "
                        f"{USER_CODE_NOTE})")
    r.add_argument("--reward-expr", dest="reward", type=_expression, default=argparse.SUPPRESS,
                   metavar="EXPR",
                   help="a reward expression over x, v, V, x_next, v_next, r, dt, for example "
                        "'-(x_next - r)**2 - 0.1*V**2' (numbers, pi, e, + - * / **, abs, min, "
                        "max, exp, log, log1p, expm1, sqrt, tanh, sin, cos, atan2, hypot, "
                        "floor, ceil, sign, clip, comparisons, and/or/not, a if c else b); same "
                        "as --reward expr:EXPR; taken as written, even when it starts with '-'")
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


def config_from_args(args: argparse.Namespace, seed: int,
                     voltages: tuple[float, ...] | None = None) -> TrainConfig:
    """The :class:`TrainConfig` named by the arguments, with ``seed`` (and ``voltages``)."""
    if voltages is None:
        voltages = voltages_option("--voltages", args.voltages)
    return TrainConfig(
        reward=args.reward, integrator=args.integrator, lr=args.lr, gamma=args.gamma,
        epsilon0=args.epsilon0, schedule=args.schedule, n_train=args.n_train, state=args.state,
        observation=args.observation, voltages=voltages,
        samples=args.samples, rounds=args.rounds, steps=args.steps, seed=seed,
        **{f: getattr(args, f) for f in CART_FIELDS},
    )


def print_json(obj, indent: int | None = 2) -> None:
    """Print ``obj`` as one deterministic JSON document on stdout (one line if no indent)."""
    sys.stdout.write(dumps(obj, indent=indent) + "\n")


# ---------------------------------------------------------------------- shared checks
def voltages_option(option: str, spec: str, max_count: int | None = None) -> tuple[float, ...]:
    """Parse a voltage-set option (``--voltages``, ``--round-to``) as ``train`` does.

    ``cartpos.learn.train_config.parse_voltages`` (``step:S``, ``LO:HI:STEP`` or a comma list) and
    its check (at least two distinct finite values); the message names ``option``. With
    ``max_count``, a grid of more voltages is refused before it is built (a grid of 10^7
    values takes a minute to build and far longer to use).
    """
    grid = grid_size(spec)
    if max_count is not None and grid is not None and grid[0] > max_count:
        raise ConfigError(f"{option} {spec!r} gives {grid[0]:,.0f} voltages; this command "
                          f"takes at most {max_count:,}")
    try:
        return parse_voltages(spec)
    except CartposError as exc:
        raise type(exc)(f"{option}: {exc}") from None


def grid_size(spec: str) -> tuple[float, float] | None:
    """``(count, step)`` of a grid voltage spec, without building it; ``None`` otherwise.

    ``None`` too for a malformed spec: :func:`voltages_option` then says what is wrong.
    """
    try:
        grid = grid_spec(spec)
    except ValueError:
        return None
    if grid is None or not (grid[1] > 0 and math.isfinite(grid[0])):
        return None
    return 2 * grid[0] / grid[1] + 1, grid[1]


def positive_int(option: str, value: int) -> int:
    """Return ``value`` if it is an integer in ``[1, 2**63 - 1]``, else :class:`ConfigError`."""
    if value < 1:
        raise ConfigError(f"{option} must be an integer >= 1, got {value}")
    if value > INT_MAX:
        raise ConfigError(f"{option} must be an integer <= 2**63 - 1, got {value}")
    return value


def add_chunk_args(p: argparse.ArgumentParser, chunk_default: str, scope: str = "") -> None:
    """``--chunk-size``, ``--backend`` and ``--ray-address``: how many runs train together, where.

    ``chunk_default`` says the command's own default chunk size (words for the help);
    ``scope`` prefixes each help text (``"with --seeds: "`` for ``cartpos train``).
    """
    p.add_argument("--chunk-size", type=int, default=None, metavar="N",
                   help=f"{scope}runs per chunk, trained and stored together in one "
                        f"transaction (default: {chunk_default}); a kill loses at most the "
                        "chunks in flight")
    p.add_argument("--backend", default="local", choices=("local", "ray"),
                   help=f"{scope}train the chunks in this process (local, default) or as Ray "
                        "tasks (ray; needs pip install 'cartpos[ray]')")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="with --backend ray: join the Ray cluster at ADDR (its head's "
                        "host:port, or auto); default: start a local Ray instance")


def check_chunk_args(args: argparse.Namespace) -> None:
    """:func:`add_chunk_args`' checks: a positive ``--chunk-size``, ``--ray-address`` with ray."""
    if args.chunk_size is not None:
        positive_int("--chunk-size", args.chunk_size)
    if args.ray_address is not None and args.backend != "ray":
        raise ConfigError(f"--ray-address {args.ray_address!r} needs --backend ray")


def seed_option(option: str, value: int) -> int:
    """Return ``value`` if it is a seed (an integer in ``[0, 2**63 - 1]``)."""
    if not 0 <= value <= INT_MAX:
        raise ConfigError(f"{option} must be >= 0 and <= 2**63 - 1, got {value}")
    return value


def add_force_arg(p: argparse.ArgumentParser) -> None:
    """``--force``: let ``--out`` replace files cartpos did not write (:mod:`cartpos.infra.io`)."""
    p.add_argument("--force", action="store_true",
                   help="replace files in --out that cartpos did not write (by default a "
                        "file of yours where the command writes one is refused, before any "
                        "work)")


def out_option(out: str | None) -> Path | None:
    """Check ``--out`` without writing anything (:func:`cartpos.infra.io.check_out_path`)."""
    return None if out is None else check_out_path(out)


def integrator_option(value: str, option: str = "--integrator") -> str:
    """Return ``value`` if it names an integrator (:data:`cartpos.core.dynamics.INTEGRATORS`)."""
    return check_choice("integrator", value, INTEGRATORS)


def integrators_option(values: list[str] | tuple[str, ...],
                       option: str = "--integrator") -> tuple[str, ...]:
    """The integrators of a repeatable ``--integrator`` (each may be a comma list), checked.

    Each name must be known and given once: ``["euler", "paper-code,exact"]`` gives
    ``("euler", "paper-code", "exact")``.
    """
    names: list[str] = []
    for v in values:
        names += [p.strip() for p in str(v).split(",") if p.strip()]
    if not names:
        raise ConfigError(f"{option} needs at least one integrator")
    for name in names:
        integrator_option(name, option)
    if len(set(names)) != len(names):
        raise ConfigError(f"{option} repeats a name: {', '.join(names)}")
    return tuple(names)


def add_engine_arg(p: argparse.ArgumentParser, allowed: tuple[str, ...] = ENGINES,
                   hidden: bool = False) -> None:
    """Add ``--engine`` (default ``auto``), with the one vocabulary of :data:`ENGINES`."""
    old = ", ".join(f"{a} = {b}" for a, b in ENGINE_ALIASES.items())
    text = (f"{', '.join(allowed)} (default auto: the compiled engine, or the reference loop "
            f"for a reward function numba cannot compile, or for one run while the compiled "
            f"engine is not cached yet; results are the same to the bit; "
            f"{old} is accepted)")
    p.add_argument("--engine", default="auto", metavar="ENGINE",
                   help=argparse.SUPPRESS if hidden else text)


def engine_option(value: str, allowed: tuple[str, ...] = ENGINES) -> str:
    """The canonical ``--engine`` name (``fast`` is ``compiled``), or :class:`ConfigError`."""
    return engine_word(value, allowed)


def seeds_option(spec: str, option: str = "--seeds", count_ok: bool = False) -> range:
    """Parse ``--seeds``: ``A:B`` (seeds ``A .. B-1``); with ``count_ok``, also ``N`` (``0:N``).

    The same parser (:func:`cartpos.core.validate.seed_range`) and messages in every command.
    """
    text = str(spec)  # no strip: the grammar is strict (ASCII digits, one ':')
    if count_ok and re.fullmatch(r"[0-9]+", text):
        n = int(text)
        positive_int(option, n)
        return range(0, n)
    return validate.seed_range(text, option)


# ---------------------------------------------------------------------- help in plain words
_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")
_DEFAULT_ROLE = re.compile(r"(?<![`\w])`([^`]+)`(?!`)")


def plain(text: str | None) -> str | None:
    """Help text without reST markup: double-backquoted literals lose their quotes.

    A role (``:mod:``, ``:func:``, ``:data:``, ...) becomes the name it points to (its last
    dotted part when the target starts with ``~``).
    """
    if not text:
        return text

    def role(m: re.Match) -> str:
        inner = m.group(1)
        if "<" in inner:  # :class:`words <target>`
            return inner.split("<", 1)[0].strip()
        return inner[1:].rsplit(".", 1)[-1] if inner.startswith("~") else inner

    text = _ROLE.sub(role, text)
    text = _LITERAL.sub(r"\1", text)
    return _DEFAULT_ROLE.sub(r"\1", text)

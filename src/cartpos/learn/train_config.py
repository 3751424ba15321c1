"""Run configuration: one frozen, validated, plain record per training run.

A :class:`TrainConfig` holds everything that determines a run, including its seed, so that
``config.to_dict()`` is a complete record a results store can key on, and
``TrainConfig.from_dict(record)`` rebuilds the same run.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

from cartpos.core.dynamics import DEFAULT_INTEGRATOR, CartFields, check_stable
from cartpos.core.keying import Keying, parse_keying
from cartpos.core.validate import FIELDS, VARIANT_SWITCHES, Record, as_voltages, check_fields
from cartpos.errors import CartposError, ConfigError, ParameterError
from cartpos.infra.resources import check_memory, fmt_bytes
from cartpos.rewards import canonical_reward
from cartpos.rewards.potential import canonical_potential

VOLTAGE_BYTES = 100
"""Bytes one voltage of a set costs while it is built and checked (floats, tuple, set)."""

MAX_VOLTAGES = 100_001
"""Most voltages a grid spec (``step:S``, ``LO:HI:STEP``) may give: a 1e-4 V grid over +-5 V.
Every greedy step of a run scans all of them and every Q-table row holds one value each, so
a larger set is refused before it is built (in study files as on the command line)."""


def voltage_grid(vmax: float = 5.0, step: float = 1.0) -> tuple[float, ...]:
    """Return the symmetric voltage set ``-vmax, -vmax + step, ..., vmax`` in V.

    Examples
    --------
    >>> voltage_grid()
    (-5.0, -4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0)
    >>> len(voltage_grid(5, 0.1))
    101
    """
    if not (math.isfinite(vmax) and vmax > 0):
        raise ParameterError(f"vmax must be a finite number > 0 V, got {vmax!r}")
    if not (math.isfinite(step) and step > 0):
        raise ParameterError(f"voltage step must be a finite number > 0 V, got {step!r}")
    count = 2 * vmax / step + 1  # may be inf for a tiny step
    if count > MAX_VOLTAGES:
        raise ParameterError(
            f"a voltage grid with step {step!r} V over +-{vmax:g} V gives {count:,.0f} "
            f"voltages, more than the {MAX_VOLTAGES:,} a voltage set may have (building it "
            f"alone needs about {fmt_bytes(VOLTAGE_BYTES * count)}, and every greedy step and "
            "Q-table row is as long); use a coarser voltage step")
    check_memory(VOLTAGE_BYTES * count,
                 f"a voltage set with step {step!r} V over +-{vmax} V ({count:.3g} voltages)",
                 "use a coarser voltage step")
    n = round(2 * vmax / step)
    if abs(n * step - 2 * vmax) > 1e-9 * max(1.0, vmax):
        raise ParameterError(f"voltage step {step!r} does not divide [-{vmax}, {vmax}] evenly")
    # round to 12 decimals so that 0.1-V grids hold 0.3, not 0.30000000000000004
    return tuple(float(round(-vmax + i * step, 12)) + 0.0 for i in range(n + 1))


def grid_spec(spec: str) -> tuple[float, float] | None:
    """``(vmax, step)`` of a grid voltage spec (``"step:S"``: +-5 V, or ``"-H:H:S"``), else None.

    Lets a caller size a grid before building it (``2 vmax / step + 1`` voltages).

    Raises
    ------
    ValueError
        If a number does not parse; :class:`ConfigError` if the range is not symmetric.
    """
    if spec.startswith("step:"):
        return 5.0, float(spec[5:])
    if spec.count(":") == 2:
        lo, hi, st = (float(p) for p in spec.split(":"))
        if lo != -hi:
            raise ConfigError(f"voltage range {spec!r} must be symmetric (lo = -hi)")
        return hi, st
    return None


def parse_voltages(spec: str) -> tuple[float, ...]:
    """Parse a voltage set: ``"step:0.5"`` (grid over +-5 V), ``"-5:5:0.5"`` or ``"-1,0,1"``.

    The result is checked as every voltage set is (:func:`cartpos.core.validate.as_voltages`: at
    least two distinct finite values).
    """
    try:
        grid = grid_spec(spec)
        values = voltage_grid(*grid) if grid else tuple(float(p) for p in spec.split(","))
    except CartposError:
        raise
    except ValueError:
        raise ConfigError(
            f"bad voltage set {spec!r}; use 'step:S', 'LO:HI:STEP' or a comma list"
        ) from None
    return as_voltages(values)


@dataclass(frozen=True)
class TrainConfig(CartFields, Record):
    """Everything that determines one tabular Q-learning run.

    Parameters
    ----------
    reward : str
        ``quadratic`` (R1), ``tent`` (R2), ``sparse`` (R3), ``expr:<expression>``, a
        registered name or ``module:function`` (see :mod:`cartpos.rewards`).
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS` (default
        :data:`~cartpos.core.dynamics.DEFAULT_INTEGRATOR`, ``euler``).
    alpha, beta, target, x_min, x_max, dt, x0, v0 : float
        The cart (see :class:`cartpos.core.dynamics.CartParams`), SI units.
    lr : float
        Learning rate ``zeta`` in (0, 1]; the paper's 0.05.
    gamma : float
        Discount in [0, 1]; the paper's 0.9.
    epsilon0 : float
        Starting exploration rate in [0, 1].
    schedule : str
        ``lin`` (paper, equation 5), ``linear`` or ``exponential``.
    n_train : int
        Schedule horizon in steps (the paper's 30000).
    eps_min : float
        Floor of the exponential schedule, in [0, 1] (whatever the schedule).
    state : str
        State keying: ``exact`` or ``bins:W[,WV]`` (see :mod:`cartpos.core.keying`).
    observation : str
        ``position`` (the paper's) or ``position-velocity``.
    voltages : tuple of float
        The action set in V; action ``i`` applies ``voltages[i]``.
    samples, rounds, steps : int
        The protocol: ``samples x rounds`` rounds of at most ``steps`` steps (100, 30, 50).
    seed : int
        Root seed of the run (a ``numpy.random.SeedSequence`` entropy), ``>= 0``.
    potential : str
        A shaping potential ``Phi(x, v)`` (an expression of ``x``, ``v`` and ``r``, see
        :mod:`cartpos.rewards.potential`), or ``""`` (default): none. With one, Q-learning
        learns from ``reward + gamma Phi(s') - Phi(s)`` (``Phi = 0`` off the track); the
        run's curves and rollouts keep the base reward. Left out of :meth:`to_dict` (and so
        of :meth:`record_id`) when empty, so unshaped configs keep their records.
    ties : str
        Greedy tie-breaking among equal Q-values: ``first`` (the lowest action index, what
        ``numpy.argmax`` does; the default), ``last`` (the highest), or ``random`` (uniformly
        among the tied actions; see :func:`cartpos.learn.qlearning.tie_key`).
    reward_of : str
        Which state a transition's reward is of: ``reached`` (``R(x_{t+1})``, the default) or
        ``left`` (``R(x_t)``: the reward is called with the state left as its next state).
    on_leave : str
        The update of a step that leaves the bounds: ``terminal`` (target ``r_t``, no
        bootstrap; the default) or ``bootstrap`` (``r_t + gamma max Q(s', .)`` of the state
        outside, whose row is created as any other). The round ends either way.
    on_cut : str
        The update of the last step of a round cut at ``steps``: ``bootstrap`` (the default)
        or ``terminal`` (target ``r_t``).
    q_init : float
        Initial value of every Q-table entry (the paper's 0), within ``+-1e12``
        (:data:`cartpos.core.validate.Q_INIT_MAX`).
    eps_clock : str
        What epsilon's schedule counts: ``step`` (every agent step, the default), ``round`` or
        ``sample``; ``n_train`` is in those units and epsilon is constant within one.
    bounds_check : str
        Where the bounds check sits: ``after`` the reward (a step that leaves is rewarded and
        updated, the default) or ``before`` it (a step that leaves ends the round with no
        reward, no update and nothing added to the round's total).
    """

    reward: str = "sparse"
    integrator: str = DEFAULT_INTEGRATOR
    lr: float = 0.05
    gamma: float = 0.9
    epsilon0: float = 1.0
    schedule: str = "lin"
    n_train: int = 30000
    eps_min: float = 0.01
    state: str = "exact"
    observation: str = "position"
    voltages: tuple[float, ...] = voltage_grid()
    samples: int = 100
    rounds: int = 30
    steps: int = 50
    seed: int = 0
    potential: str = ""
    ties: str = "first"
    reward_of: str = "reached"
    on_leave: str = "terminal"
    on_cut: str = "bootstrap"
    q_init: float = 0.0
    eps_clock: str = "step"
    bounds_check: str = "after"

    schema_fields: ClassVar[tuple[str, ...]] = (
        *VARIANT_SWITCHES, "integrator", "schedule", "lr", "gamma", "epsilon0", "eps_min",
        "q_init", "n_train", "samples", "rounds", "steps", "seed")
    """The config's own words and numbers, checked by the one schema
    (:data:`cartpos.core.validate.FIELDS`; an unknown word raises
    :class:`~cartpos.errors.UnknownNameError`); the cart's are
    :data:`cartpos.core.dynamics.CART_FIELDS`."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "reward", canonical_reward(self.reward))
        object.__setattr__(self, "potential", canonical_potential(self.potential))
        check_fields(self, self.schema_fields)  # words and numbers: the one schema
        parse_keying(self.state, self.observation)
        object.__setattr__(self, "voltages", as_voltages(self.voltages))
        check_stable(self.integrator, self._check_cart())  # the cart fields, stored as floats
        self.keying.check_span(self.x_min, self.x_max, self.v0)

    def with_seed(self, seed: int) -> TrainConfig:
        """Return this config with another ``seed``: :meth:`replace` checking only the seed.

        Nothing else the checks look at depends on the seed, and the other fields are this
        validated config's, so only the seed is checked (by the schema, as in
        :meth:`replace`). For the runs of a study cell, which differ only in their seed.

        Raises
        ------
        ConfigError
            If ``seed`` is not an integer >= 0.
        """
        new = copy.copy(self)
        object.__setattr__(new, "seed", seed)
        check_fields(new, ("seed",))
        return new

    def to_dict(self) -> dict:
        """The record of :meth:`Record.to_dict`, without the fields at their defaults.

        No ``potential`` key when there is none, and no variant field at its default: so a
        config of the paper's text keeps the record (and :meth:`record_id`, and every store
        key) it had before these fields existed.
        """
        d = super().to_dict()
        if not d["potential"]:
            del d["potential"]
        for name, default in VARIANT_DEFAULTS.items():
            if d[name] == default:
                del d[name]
        return d

    def variant(self) -> dict:
        """The implementation variant fields that differ from the paper's text (name: value)."""
        return {n: getattr(self, n) for n, d in VARIANT_DEFAULTS.items() if getattr(self, n) != d}

    # ------------------------------------------------------------------ derived
    @cached_property
    def variant_codes(self) -> tuple[int, ...]:
        """:func:`variant_codes` of this config (kept: the engine asks per run, often)."""
        return tuple(VARIANT_CHOICES[n].index(getattr(self, n)) for n in VARIANT_CHOICES)

    @property
    def keying(self) -> Keying:
        """The parsed state keying."""
        return parse_keying(self.state, self.observation)

    @property
    def max_steps(self) -> int:
        """Upper bound on the number of agent steps of the run (``samples rounds steps``)."""
        return self.samples * self.rounds * self.steps

VARIANT_CHOICES: dict[str, tuple[str, ...]] = {name: FIELDS[name].choices
                                               for name in VARIANT_SWITCHES}
"""The implementation-variant switches and their choices (the schema's words); the first is
the default."""

VARIANT_DEFAULTS: dict[str, object] = {
    **{name: choices[0] for name, choices in VARIANT_CHOICES.items()}, "q_init": 0.0,
}
"""Every variant field with its default: the reading of the paper's text (see docs/forensics.md)."""


def variant_codes(config: TrainConfig) -> tuple[int, int, int, int, int, int]:
    """The engine's integer codes of ``config``'s switches: the index of each choice.

    In the order ``ties, reward_of, on_leave, on_cut, eps_clock, bounds_check``; all 0 for the
    paper's text.
    """
    return config.variant_codes


PAPER_RUNS: dict[str, dict] = {
    "R1": {"reward": "quadratic", "dt": 0.2},
    "R2": {"reward": "tent", "dt": 0.1},
    "R3": {"reward": "sparse", "dt": 0.2},
}
"""The paper's three runs: R2 uses ``dt = 0.1`` s ("because it leads to better results")."""

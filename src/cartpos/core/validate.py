"""Checks shared by every frozen config: numbers, integers, voltage sets, plain-dict records."""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Iterable
from dataclasses import asdict, dataclass, fields
from typing import ClassVar

import numpy as np

from cartpos.errors import CartposError, ConfigError, UnknownNameError


def as_float(name: str, value, error: type[CartposError] = ConfigError) -> float:
    """Return ``value`` as a finite ``float``, else raise ``error`` naming it and its value.

    A bool is refused (``True`` is not the number 1 here: ``dt=True`` is a mistake).
    """
    if isinstance(value, (bool, np.bool_)):
        raise error(f"{name} must be a number, got {value!r}")
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise error(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(f):
        raise error(f"{name} must be finite, got {value!r}")
    return f


INT_MAX = 2**63 - 1
"""Largest integer a config may hold: counts and seeds are packed as int64 for the engine."""


def as_int(name: str, value, lowest: int, error: type[CartposError] = ConfigError) -> int:
    """Return ``value`` as an ``int`` in ``[lowest, INT_MAX]`` (bools refused), else ``error``.

    The upper bound is :data:`INT_MAX` (``2**63 - 1``): the engine and the files hold these
    numbers as 64-bit integers, so a larger one (such as a seed ``2**70``) is refused here
    rather than overflowing after the work.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise error(f"{name} must be an integer, got {value!r}")
    if int(value) < lowest:
        raise error(f"{name} must be >= {lowest}, got {value!r}")
    if int(value) > INT_MAX:
        raise error(f"{name} must be <= 2**63 - 1 = {INT_MAX}, got {value!r}")
    return int(value)


MAX_SEEDS = 2**63 - 1
"""Most seeds a seed range may hold: what a Python ``range`` can count (``len``), so only
``0:2**63`` itself is beyond it. Huge ranges are fine for ``status``, ``export`` and
``report``; ``run`` sizes its missing runs against the disk and memory first."""

_SEED_RANGE = re.compile(r"(-?[0-9]+):(-?[0-9]+)", re.ASCII)
"""The grammar of a seed range: ASCII digits, one colon, ASCII digits (nothing else)."""


def seed_range(text, where: str, error: type[CartposError] = ConfigError) -> range:
    """Parse ``"A:B"`` into ``range(A, B)``: seeds ``A .. B-1``, ``0 <= A < B <= 2**63``.

    At most :data:`MAX_SEEDS` seeds.
    The one parser of seed ranges (``cartpos train --seeds``, ``cartpos study run --seeds``,
    a study file's ``seeds``); ``where`` names the value in the message of ``error``.
    """
    if not isinstance(text, str):
        raise error(f"{where} must be a string 'A:B' (B exclusive), got {text!r}")
    m = _SEED_RANGE.fullmatch(text)
    if m is None:
        raise error(f"{where} must be 'A:B' with integers (B exclusive), got {text!r} (only "
                    "the digits 0-9 and one ':'; no spaces, signs or '_')")
    if len(m.group(1)) > 40 or len(m.group(2)) > 40:  # int() of a huge string is slow
        raise error(f"{where} {text[:50]!r}: seeds must be <= 2**63 - 1 (B <= 2**63)")
    lo, hi = int(m.group(1)), int(m.group(2))
    if lo < 0:
        raise error(f"{where} {text!r}: seeds must be >= 0")
    if hi <= lo:
        raise error(f"{where} {text!r} is reversed or empty: need A < B")
    if hi - 1 > INT_MAX:
        raise error(f"{where} {text!r}: seeds must be <= 2**63 - 1 (B <= 2**63)")
    if hi - lo > MAX_SEEDS:
        raise error(f"{where} {text!r} holds {hi - lo:,} seeds, more than the 2**63 - 1 = "
                    f"{MAX_SEEDS:,} a seed range may hold; give a shorter range (or start "
                    "at 1)")
    return range(lo, hi)


def as_pair(label: str, value, error: type[CartposError] = ConfigError) -> tuple[float, float]:
    """``value`` as a ``(low, high)`` pair of finite floats with ``low <= high``, else ``error``.

    A start range (m or m/s) of an environment or of a reset; ``label`` names it in the
    message (``"x0_range"``, ``"reset option x0_range"``).
    """
    bad = error(f"{label} must be a (low, high) pair of finite numbers with low <= high, got "
                f"{value!r}")
    if isinstance(value, (str, bytes, dict)) or not isinstance(value, Iterable):
        raise bad
    items = list(value)
    if len(items) != 2 or any(isinstance(v, (bool, str, bytes)) for v in items):
        raise bad
    try:
        lo, hi = (float(v) for v in items)
    except (TypeError, ValueError):
        raise bad from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise bad
    return lo + 0.0, hi + 0.0


def as_voltage_set(label: str, values, unit: str = "V",
                   error: type[CartposError] = ConfigError) -> tuple[float, ...]:
    """``values`` as an action set of voltages: numbers, distinct, not all zero, at least two.

    Each refusal names ``label`` and the bad value (the entry, the repeated voltage).
    """
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise error(f"{label} must be a sequence of numbers ({unit}), got {values!r}")
    volts = tuple(as_float(f"every entry of {label}", v, error) + 0.0 for v in values)
    if volts and not any(volts):
        raise error(f"{label} must include a nonzero voltage, got {volts!r}")
    seen: set[float] = set()
    for v in volts:
        if v in seen:
            raise error(f"{label} must be distinct, got {v!r} twice in {volts!r}")
        seen.add(v)
    return as_voltages(volts)


def as_voltages(values) -> tuple[float, ...]:
    """Return a voltage set as a tuple of at least two distinct finite floats (V)."""
    volts = tuple(float(v) + 0.0 for v in values)
    if len(volts) < 2 or not all(math.isfinite(v) for v in volts) or \
            len(set(volts)) != len(volts):
        raise ConfigError(f"voltages must be at least two distinct finite values, got {volts!r}")
    return volts


class Record:
    """Mixin for frozen config dataclasses: validated copies and plain-``dict`` round trips.

    ``to_dict()`` gives a JSON-ready record (tuples as lists) that a results store can hold
    and key on; ``from_dict(record)`` rebuilds the same config, refusing unknown keys.
    """

    record_name: ClassVar[str] = "config"
    """What the record is called in error messages."""

    schema_fields: ClassVar[tuple[str, ...]] = ()
    """The record's fields that the one schema (:data:`FIELDS`) checks, in that order (its
    words and numbers; a config's ``__post_init__`` calls :func:`check_fields` on them)."""

    def _unknown(self_or_cls, keys) -> None:
        unknown = set(keys) - {f.name for f in fields(self_or_cls)}
        if unknown:
            raise ConfigError(
                f"unknown {self_or_cls.record_name} field(s): {', '.join(sorted(unknown))}"
            )

    def replace(self, **changes):
        """Return a validated copy with some fields changed."""
        self._unknown(changes)
        d = asdict(self)
        d.update(changes)
        return type(self)(**d)

    def to_dict(self) -> dict:
        """Return the config as a JSON-ready ``dict`` (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def record_id(self) -> str:
        """Return a stable 16-hex-digit id of the config: a results store's key.

        The SHA-256 of the record's canonical JSON (sorted keys), so equal configs get equal
        ids on any machine and a resumed sweep can tell which runs it already holds.
        """
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]

    @classmethod
    def from_dict(cls, record: dict):
        """Rebuild a config from :meth:`to_dict` output, refusing unknown keys."""
        if not isinstance(record, dict):
            raise ConfigError(
                f"a {cls.record_name} must be a mapping, got {type(record).__name__}"
            )
        Record._unknown(cls, record)
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in record.items()})


# ---------------------------------------------------------------------- the field schema
@dataclass(frozen=True)
class Field:
    """One value a config, a study file or an environment takes: its type, range or choices.

    The one schema of every such value (:data:`FIELDS`):
    :class:`~cartpos.core.dynamics.CartParams` (and so every config and environment built on
    the cart), :class:`~cartpos.learn.train_config.TrainConfig`,
    :class:`~cartpos.deep.DeepConfig`, :class:`~cartpos.envs.env.EnvSettings` and the study
    file reader check their values here, so a value is accepted or refused alike wherever it
    is given, with the same one-line message.

    Parameters
    ----------
    name : str
        The field's name (as in the configs and study files).
    kind : {"float", "int", "choice", "str", "dtype", "pair", "voltages"}
        A finite float (ints accepted and converted), an integer (a bool is never a number),
        one of the words ``choices``, a string (matching ``pattern`` if one is given), a
        numpy dtype or its name among ``choices`` (stored as the name), a ``(low, high)``
        pair of finite numbers within the range (:func:`as_pair`), or a voltage set
        (:func:`as_voltage_set`).
    unit : str
        SI unit, for messages and docs (``""``: dimensionless).
    low, high : float or None
        The range's ends (``None``: unbounded on that side).
    low_open, high_open : bool
        Whether that end is excluded.
    rule : str
        The range in words, for the message ``"<name> must <rule>, got <value>"``; by default
        written from the ends (the choices, for a word).
    positive : bool
        Whether a value ``<= 0`` is refused first as "must be > 0" (a positive quantity whose
        range starts above 0, such as ``dt``).
    doc : str
        Why the range is what it is (one sentence).
    choices : tuple of str
        The words a ``"choice"`` field takes, the default first where it has one (an
        integrator's, schedule's or switch's code is its index here).
    pattern : str
        A regular expression the whole of a ``"str"`` field must match (``""``: any string).
    message : str
        When given, every refusal of the value reads ``"<name> <message>, got <value>"``
        (for example ``"must be an integer >= 1 (steps)"``), whatever was wrong with it.
    label : str
        What the messages call the value (default ``name``; ``"deep algorithm"`` for
        ``algo``).
    """

    name: str
    kind: str = "float"
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    rule: str = ""
    positive: bool = False
    doc: str = ""
    choices: tuple[str, ...] = ()
    pattern: str = ""
    message: str = ""
    label: str = ""

    def range_text(self) -> str:
        """The range in words: ``"lie in (0, 1]"``, ``"be > 0 s"``, ``"be >= 1"``."""
        if self.rule:
            return self.rule
        if self.kind == "choice":
            return "be one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "str":
            return "be a string"
        u = f" {self.unit}" if self.unit else ""
        if self.low is not None and self.high is not None:
            lo, hi = "(" if self.low_open else "[", ")" if self.high_open else "]"
            return f"lie in {lo}{_num(self.low)}, {_num(self.high)}{hi}{u}"
        if self.low is not None:
            return f"be {'>' if self.low_open else '>='} {_num(self.low)}{u}"
        if self.high is not None:
            return f"be {'<' if self.high_open else '<='} {_num(self.high)}{u}"
        return "be finite"

    def contains(self, value: float) -> bool:
        """Whether the number ``value`` lies in the range."""
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            return False
        return not (self.high is not None and
                    (value > self.high or (self.high_open and value == self.high)))

    def check(self, value, error: type[CartposError] = ConfigError, label: str = "", *,
              where: str = "", strict: bool = False, optional: bool = False):
        """``value`` as the field's type within its range (or among its choices), else ``error``.

        Parameters
        ----------
        value
            The value given.
        error : type of CartposError
            What a refusal raises (its one-line message names ``label`` and ``value``).
        label : str
            Names the value in the message (default the field's name).
        where : str
            Where the value was given (a study file's place), put before the message as
            ``"<where>: ..."``.
        strict : bool
            Refuse a string where a number is wanted (a study file's TOML has types; a
            config's keyword ``lr="0.5"`` is converted).
        optional : bool
            Accept ``None`` (no value: an environment without a horizon of its own); the
            field's ``message`` then reads ``"<message> or None"``.
        """
        label = label or self.label or self.name
        if optional and value is None:
            return None
        try:
            return self._check(value, error, label, strict)
        except CartposError as exc:
            if not (self.message or where):
                raise
            text = (f"{label} {self.message}{' or None' if optional else ''}, got {value!r}"
                    if self.message else str(exc))
            raise error(f"{where}: {text}" if where else text) from None

    def _check(self, value, error: type[CartposError], label: str, strict: bool):
        """:meth:`check` without the place and the field's own message."""
        if self.kind == "choice":
            if not isinstance(value, str):
                raise error(f"{label} must {self.range_text()}, got {value!r}")
            if value not in self.choices:
                raise error(f"unknown {label} {value!r}; allowed: "
                            f"{', '.join(repr(c) for c in self.choices)}")
            return value
        if self.kind == "str":
            if not isinstance(value, str) or (self.pattern and
                                              re.fullmatch(self.pattern, value) is None):
                raise error(f"{label} must {self.rule or 'be a string'}, got {value!r}")
            return value
        if self.kind == "dtype":
            try:
                name = None if isinstance(value, bool) else np.dtype(value).name
            except (TypeError, ValueError):
                name = None
            if name not in self.choices:
                raise error(f"{label} must {self.range_text()}, got {value!r}")
            return name
        if self.kind == "pair":
            lo, hi = as_pair(label, value, error)
            if not (self.contains(lo) and self.contains(hi)):
                raise error(f"{label} must {self.range_text()}, got {value!r}")
            return lo, hi
        if self.kind == "voltages":
            return as_voltage_set(label, value, self.unit, error)
        if strict and not isinstance(value, (int, float)):
            raise error(f"{label} must be {'an integer' if self.kind == 'int' else 'a number'},"
                        f" got {value!r}")
        if self.kind == "int":
            got = as_int(label, value, int(self.low if self.low is not None else -INT_MAX),
                         error)
        else:
            got = as_float(label, value, error) + 0.0
        if self.positive and got <= 0:
            raise error(f"{label} must be > 0{' ' + self.unit if self.unit else ''}, got "
                        f"{value!r}")
        if not self.contains(got):
            raise error(f"{label} must {self.range_text()}, got {value!r}")
        return got


def _num(x: float) -> str:
    """A range end as written in messages: ``1``, ``0.5``, ``1e+06``, ``2**63 - 1``."""
    if x == INT_MAX:
        return "2**63 - 1"
    return f"{x:g}" if isinstance(x, float) else str(x)


POSITION_MAX = 1e9
"""Largest magnitude of a position on the track, in m: ends, target and start.

A million kilometres: far beyond any cart, and small enough that the track's length, a
squared distance (R1) and a bin count stay finite in double precision."""

SPEED_MAX = 1e9
"""Largest magnitude of a start velocity, in m/s (a start speed beyond it leaves any
track within one step and overflows the squared speeds of the rewards' arithmetic)."""

DT_MIN, DT_MAX = 1e-9, 1e4
"""The time step's range, in s: below a nanosecond a step no longer moves a cart on a track
of metres in double precision (``x + dt v == x``), above 10^4 s a step is no sampling."""

Q_INIT_MAX = 1e12
"""Largest magnitude of the initial Q-value (in reward units): the first updates subtract it
from a target, which must stay finite."""

_UNIT = dict(low=0.0, high=1.0)

FIELDS: dict[str, Field] = {f.name: f for f in (
    # the cart (CartParams, and every config and environment built on it)
    Field("alpha", unit="1/s", high=0.0, high_open=True,
          rule="be < 0 (the paper's plant is damped)",
          doc="the velocity coefficient of x'' = alpha x' + beta V"),
    Field("beta", unit="m/(s^2 V)", low=0.0, low_open=True, rule="be > 0",
          doc="the voltage gain; a cart whose state overflows stops at its first "
              "non-finite step with a one-line error"),
    Field("target", unit="m", low=-POSITION_MAX, high=POSITION_MAX,
          doc="the desired position r, on the track"),
    Field("x_min", unit="m", low=-POSITION_MAX, high=POSITION_MAX, doc="the track's lower end"),
    Field("x_max", unit="m", low=-POSITION_MAX, high=POSITION_MAX, doc="the track's upper end"),
    Field("dt", unit="s", low=DT_MIN, high=DT_MAX, positive=True,
          doc="the time step (see DT_MIN, DT_MAX)"),
    Field("x0", unit="m", low=-POSITION_MAX, high=POSITION_MAX,
          doc="the start position, on the track"),
    Field("v0", unit="m/s", low=-SPEED_MAX, high=SPEED_MAX, doc="the start velocity"),
    # tabular Q-learning (TrainConfig)
    Field("lr", low=0.0, high=1.0, low_open=True, doc="the learning rate zeta"),
    Field("gamma", **_UNIT, doc="the discount"),
    Field("epsilon0", **_UNIT, doc="the starting exploration rate"),
    Field("eps_min", **_UNIT, doc="the exponential schedule's floor, a probability"),
    Field("q_init", low=-Q_INIT_MAX, high=Q_INIT_MAX, doc="every Q-value's start"),
    Field("n_train", "int", "steps", low=1, high=INT_MAX, doc="the schedule's horizon"),
    Field("samples", "int", low=1, high=INT_MAX, doc="samples of the protocol"),
    Field("rounds", "int", low=1, high=INT_MAX, doc="rounds per sample"),
    Field("steps", "int", "steps", low=1, high=INT_MAX, doc="most steps of a round"),
    Field("seed", "int", low=0, high=INT_MAX, doc="the run's root seed"),
    # the deep agents (DeepConfig) and the environments (EnvSettings)
    Field("algo", "choice", choices=("dqn", "ppo", "sac", "td3"), label="deep algorithm",
          doc="the deep agent: DQN and PPO on the voltage set, SAC and TD3 on the continuous "
              "voltage"),
    Field("horizon", "int", "steps", low=1, high=INT_MAX, message="must be a positive integer",
          doc="steps of an episode (an environment's may be None: the spec's time limit)"),
    Field("total_timesteps", "int", "steps", low=1, high=INT_MAX, doc="the training budget"),
    Field("n_envs", "int", low=1, high=INT_MAX, doc="environments stepped together"),
    Field("buffer_size", "int", low=1, high=INT_MAX, doc="replay capacity (transitions)"),
    Field("learning_starts", "int", "steps", low=0, high=INT_MAX, doc="random steps first"),
    Field("batch_size", "int", low=1, high=INT_MAX, doc="minibatch size"),
    Field("train_freq", "int", "steps", low=1, high=INT_MAX, doc="steps between updates"),
    Field("gradient_steps", "int", low=1, high=INT_MAX, doc="gradient steps per update"),
    Field("target_update_interval", "int", "steps", low=1, high=INT_MAX,
          doc="DQN: steps between target copies"),
    Field("n_steps", "int", "steps", low=1, high=INT_MAX, doc="PPO: steps per rollout"),
    Field("n_epochs", "int", low=1, high=INT_MAX, doc="PPO: passes over a rollout"),
    Field("torch_threads", "int", low=1, high=INT_MAX, doc="CPU threads of torch"),
    Field("learning_rate", low=0.0, high=1.0, low_open=True, doc="Adam's step size"),
    Field("exploration_fraction", **_UNIT, doc="DQN: share of the budget epsilon falls over"),
    Field("exploration_final_eps", **_UNIT, doc="DQN: the final epsilon"),
    Field("tau", **_UNIT, doc="SAC/TD3: the Polyak coefficient"),
    Field("gae_lambda", **_UNIT, doc="PPO: the GAE parameter"),
    Field("clip_range", low=0.0, high=1.0, low_open=True, doc="PPO: the clipping parameter"),
    Field("ent_coef", low=0.0, high=1e6, doc="PPO: the entropy bonus coefficient"),
    # the words of a config: the integrator, the schedule, the keying, the variant switches
    Field("integrator", "choice", choices=("euler", "semi-implicit", "exact", "paper-code"),
          doc="how a step is integrated (its code is its index; the default is "
              "cartpos.core.dynamics.DEFAULT_INTEGRATOR)"),
    Field("schedule", "choice", choices=("lin", "linear", "exponential"),
          doc="epsilon's schedule (lin: the paper's equation 5)"),
    Field("observation", "choice", choices=("position", "position-velocity"),
          doc="what a state key or an observation holds"),
    Field("action_type", "choice", choices=("discrete", "continuous"), label="action type",
          doc="an environment's actions: the voltage set, or one voltage in [-vmax, vmax]"),
    Field("render_mode", "choice", choices=("rgb_array", "ansi"), label="render mode",
          doc="an environment's rendering (or None: none)"),
    Field("voltages", "voltages", "V",
          rule="be at least two distinct finite values, not all zero",
          doc="an environment's discrete action set (or None: the integers -5..5)"),
    Field("dtype", "dtype", choices=("float32", "float64"),
          rule="be one of float32, float64",
          doc="an environment's observation dtype, a name or a numpy dtype (the state is "
              "always float64)"),
    Field("x0_range", "pair", "m",
          rule="be a (low, high) pair of finite numbers with low <= high",
          doc="an environment's start positions, drawn per reset (or None: x0); on the track"),
    Field("v0_range", "pair", "m/s", low=-SPEED_MAX, high=SPEED_MAX,
          rule=f"lie within +-{SPEED_MAX:g} m/s (the start velocity's range, as v0's)",
          doc="an environment's start velocities, drawn per reset (or None: v0)"),
    Field("state", "str", doc="the state keying: exact or bins:W[,WV] (cartpos.core.keying)"),
    Field("reward", "str", doc="a built-in, registered, expr: or module:function reward"),
    Field("potential", "str", doc="a shaping potential Phi(x, v), or empty: none"),
    Field("ties", "choice", choices=("first", "last", "random"),
          doc="greedy tie-breaking among equal Q-values"),
    Field("reward_of", "choice", choices=("reached", "left"),
          doc="the state a transition's reward is of"),
    Field("on_leave", "choice", choices=("terminal", "bootstrap"),
          doc="the update of a step that leaves the bounds"),
    Field("on_cut", "choice", choices=("bootstrap", "terminal"),
          doc="the update of a round's last step cut at steps"),
    Field("eps_clock", "choice", choices=("step", "round", "sample"),
          doc="what epsilon's schedule counts"),
    Field("bounds_check", "choice", choices=("after", "before"),
          doc="whether the bounds check sits after the reward or before it"),
    # a study file's own values (cartpos.study.spec)
    Field("name", "str", pattern=r"[A-Za-z0-9][A-Za-z0-9_.-]*",
          rule="be a string of letters, digits, '-', '_' or '.'",
          doc="a study's name; it names the study's store"),
    Field("title", "str", doc="a study's title"),
    Field("description", "str", doc="a study's description"),
    Field("chunk_size", "int", "runs", low=1, high=INT_MAX, message="must be an integer >= 1",
          doc="runs per chunk, the unit of work written in one transaction"),
    Field("band", unit="m", low=0.0, low_open=True, message="must be a number > 0 (m)",
          doc="the half-width of the task's band r +- band"),
    Field("hold", "int", "steps", low=1, high=INT_MAX, message="must be an integer >= 1 (steps)",
          doc="the last steps of the horizon a success spends in the band"),
    Field("exit_within", "int", "steps", low=1, high=INT_MAX,
          message="must be an integer >= 1 (steps)",
          doc="the steps within which sample 1's exits count (report option)"),
)}
"""Every value of the configs, environments and study files, by name (:class:`Field`): one
schema."""


VARIANT_SWITCHES: tuple[str, ...] = ("ties", "reward_of", "on_leave", "on_cut", "eps_clock",
                                     "bounds_check")
"""The implementation-variant switches of a Q-learning config, in the engine's code order;
their words are the schema's (the first the default: the paper's text)."""


def check_fields(record, names, error: type[CartposError] = ConfigError, *,
                 word_error: type[CartposError] = UnknownNameError,
                 optional: tuple[str, ...] = ()) -> None:
    """Check the fields ``names`` of the frozen dataclass ``record`` and store their values.

    Each value is replaced by :meth:`Field.check`'s (a float for a float field), so a config
    never holds ``True`` or ``1`` where it means ``1.0``.

    Parameters
    ----------
    record : frozen dataclass
    names : sequence of str
        Entries of :data:`FIELDS`, checked in this order.
    error : type of CartposError
        What a refused number or string raises.
    word_error : type of CartposError
        What a refused word of a ``"choice"`` field raises (an unknown name).
    optional : tuple of str
        The names that may be ``None`` (:meth:`Field.check`'s ``optional``).
    """
    for name in names:
        f = FIELDS[name]
        got = f.check(getattr(record, name), word_error if f.kind == "choice" else error,
                      optional=name in optional)
        object.__setattr__(record, name, got)


def schema_table() -> str:
    """The schema as a Markdown table (name, type, unit, range, meaning), for the docs."""
    lines = ["| field | type | unit | range | meaning |", "|---|---|---|---|---|"]
    for f in FIELDS.values():
        rng = f.range_text().removeprefix("lie in ").removeprefix("be ")
        lines.append(f"| `{f.name}` | {f.kind} | {f.unit or '-'} | {rng} | {f.doc} |")
    return "\n".join(lines)

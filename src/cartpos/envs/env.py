"""The Gymnasium environment: a thin shell over the dynamics and the rewards.

:class:`EnvSettings` validates the environment's arguments once and derives what both the
single environment (:class:`CartPositionEnv`) and the native vector environment
(:class:`cartpos.envs.vector_env.CartPositionVectorEnv`) need: the cart, the action set, the
observation bounds, the render rate. The two environments take the very same keyword
arguments because both pass them to :class:`EnvSettings`.
"""

from __future__ import annotations

import math
import sys
import warnings
from dataclasses import dataclass, fields
from functools import cached_property
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import logger, spaces

from cartpos.core.dynamics import (
    DEFAULT_INTEGRATOR,
    CartFields,
    CartParams,
    Track,
    check_stable,
    integrator_code,
    off_track,
    track_of,
    transition,
)
from cartpos.core.validate import FIELDS, as_pair, check_fields
from cartpos.envs.task_spec import TaskSpec, task_spec
from cartpos.envs.vector_rewards import ArrayReward, env_array_reward, env_reward
from cartpos.errors import ConfigError, ParameterError
from cartpos.learn.finite_checks import REWARD, SHAPED, STATE, rollout_where, transition_error
from cartpos.learn.train_config import voltage_grid
from cartpos.rewards import TransitionFn, canonical_reward, transition_reward
from cartpos.rewards.potential import canonical_potential

ENV_ID = "cartpos/CartPosition-v0"
"""The paper's environment: position observation (float64), a fixed start at rest at 0."""

ENV_VEL_ID = "cartpos/CartPositionVel-v0"
"""The practitioners' default: position-velocity observation (a Markov state), float32."""

VEL_ID_KWARGS: dict[str, Any] = {"observation": "position-velocity", "dtype": "float32"}
"""The keyword arguments :data:`ENV_VEL_ID` registers on top of the paper's defaults."""

REWARD_THRESHOLD = 207.0
"""``reward_threshold`` registered for both ids: 90% of the proven best R3 return, 230, of
their default task (sparse, euler, from rest at 0, 50 steps; ``cartpos optimal``; a test
checks). A made environment's ``spec.reward_threshold`` is its own task's
(:mod:`cartpos.envs.task_spec`)."""

SHAPING_GAMMA = 0.9
"""The shaping discount when a ``potential`` is given without ``gamma`` (the paper's 0.9)."""

MAX_EPISODE_STEPS = 50
"""The time limit registered on the spec (the paper's 50 steps per round)."""

ACTION_TYPES: tuple[str, ...] = FIELDS["action_type"].choices
"""An environment's action types (the schema's words)."""

RENDER_MODES: tuple[str, ...] = FIELDS["render_mode"].choices
"""An environment's render modes besides None (the schema's words)."""

RESET_OPTIONS = ("x0", "v0", "x0_range", "v0_range")
"""Keys ``reset(options=...)`` accepts: a fixed start position (m) and velocity (m/s), or a
``(low, high)`` range to draw each uniformly from (for that reset only)."""

DTYPES: tuple[str, ...] = FIELDS["dtype"].choices
"""Observation dtypes the environments offer (the schema's words)."""

HIDDEN_VELOCITY_WARNING = (
    "cartpos: the 'position' observation hides the cart's velocity under integrator {0!r} "
    "(the next position depends on it), so the task is partially observed, as in the "
    "paper. Pass observation='position-velocity', or use 'cartpos/CartPositionVel-v0', "
    "for a Markov state."
)
"""Warned once per process (whatever the integrator) when an environment observes only the
position of a cart whose velocity carries memory (``euler`` and ``exact`` always; see
:attr:`EnvSettings.markov_position`), at the user's line."""

_hidden_velocity_warned = False
"""Whether :data:`HIDDEN_VELOCITY_WARNING` was given in this process."""

_SKIPPED_FRAMES = (str(Path(__file__).resolve().parent), str(Path(gym.__file__).resolve().parent))
"""Folders of the frames a warning skips to reach the user's line: cartpos, Gymnasium."""


def user_stacklevel() -> int:
    """The ``stacklevel`` that points the caller's warning at the user's line.

    That is the first frame outside cartpos and Gymnasium (1 would be the caller itself).
    """
    frame, level = sys._getframe(1), 1
    while frame.f_back is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(
            _SKIPPED_FRAMES):
        frame, level = frame.f_back, level + 1
    return level

_THETAS = (0.25, 0.5, 1.0, 2.0, 4.0)
"""Thresholds ``theta`` (in units of ``u``) of the track's speed bound; the least bound wins."""

STEP_AFTER_END_WARNING = (
    "You are calling 'step()' even though this environment has already returned "
    "terminated = True (or truncated = True at its own horizon). You should always call "
    "'reset()' once you receive 'terminated = True' -- any further steps are undefined "
    "behavior."
)
"""Gymnasium's (CartPole's) warning for a step after the episode ended."""

_EPS = float(np.finfo(np.float64).eps)


@dataclass(frozen=True)
class EnvSettings(CartFields):
    """The validated arguments of the cart environments (single and vector).

    Parameters
    ----------
    alpha, beta, target, x_min, x_max, dt, x0, v0 : float
        The cart (:class:`~cartpos.core.dynamics.CartParams`, SI units). ``target`` must lie on the
        track ``[x_min, x_max]``.
    reward : str
        ``quadratic`` (R1), ``tent`` (R2), ``sparse`` (R3), an alias ``R1``..``R3``, a
        registered name or ``"module:function"`` (see :mod:`cartpos.rewards`).
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS` (default
        :data:`~cartpos.core.dynamics.DEFAULT_INTEGRATOR`, ``euler``); must be stable for the cart.
    horizon : int or None
        Steps after which the environment truncates an episode itself. ``None`` (default)
        leaves the time limit to the spec's ``TimeLimit`` (``max_episode_steps``, 50).
    voltages : sequence of float or None
        The discrete action set in V (default the integers -5..5): at least two distinct
        finite values, not all zero.
    observation : str
        ``position`` (the paper's) or ``position-velocity``.
    action_type : str
        ``discrete`` or ``continuous``.
    render_mode : str or None
        ``None``, ``"rgb_array"`` or ``"ansi"``.
    x0_range, v0_range : (float, float) or None
        Draw the start position (m, on the track) / velocity (m/s) of every reset uniformly
        from ``[low, high]`` with the environment's ``np_random``, in place of the fixed
        ``x0`` / ``v0`` (``None``, the default: the fixed start). Autoreset uses them too.
    dtype : str or numpy dtype
        ``float64`` (default) or ``float32``: the dtype of observations and of the
        observation space (the state itself is always float64).
    gamma : float or None
        Discount of the shaping term, in [0, 1]; only with a ``potential`` (give the agent's
        own discount; default :data:`SHAPING_GAMMA`, the paper's 0.9). Without a potential
        it is refused, since nothing would use it.
    potential : str or None
        A shaping potential ``Phi(x, v)``, an expression of ``x``, ``v`` and ``r`` such as
        ``"-abs(x - r)"`` (:mod:`cartpos.rewards.potential`): each step then returns
        ``reward + gamma Phi(x', v') - Phi(x, v)``, with ``Phi = 0`` after the cart leaves the
        track (terminal), which leaves the optimal policies unchanged (Ng, Harada and
        Russell 1999). None (default): the reward itself.
    """

    reward: str = "sparse"
    integrator: str = DEFAULT_INTEGRATOR
    horizon: int | None = None
    voltages: tuple[float, ...] | None = None
    observation: str = "position"
    action_type: str = "discrete"
    render_mode: str | None = None
    x0_range: tuple[float, float] | None = None
    v0_range: tuple[float, float] | None = None
    dtype: str = "float64"
    gamma: float | None = None
    potential: str | None = None

    schema_fields: ClassVar[tuple[str, ...]] = ("horizon", "observation", "action_type",
                                                "render_mode", "gamma", "voltages", "dtype",
                                                "x0_range", "v0_range")
    """The settings checked by the one schema (:data:`cartpos.core.validate.FIELDS`): words,
    numbers, the voltage set, the dtype and the start ranges (:data:`OPTIONAL` may be None);
    the cart's are :data:`cartpos.core.dynamics.CART_FIELDS`."""

    OPTIONAL: ClassVar[tuple[str, ...]] = ("horizon", "render_mode", "gamma", "voltages",
                                           "x0_range", "v0_range")
    """The settings that may be None (a default, or nothing, stands in)."""

    def __post_init__(self) -> None:
        params = self._check_cart()  # the schema (cartpos.core.validate.FIELDS), stored as floats
        if not params.x_min <= params.target <= params.x_max:
            raise ParameterError(
                f"target must lie on the track [{params.x_min}, {params.x_max}], got "
                f"{params.target!r}"
            )
        integrator_code(self.integrator)  # refuses an unknown integrator
        check_stable(self.integrator, params)
        transition_reward(self.reward)  # refuses unknown rewards now, not at the first step
        given = self.x0_range
        check_fields(self, self.schema_fields, optional=self.OPTIONAL)  # the one schema
        if self.voltages is None:
            object.__setattr__(self, "voltages", voltage_grid())
        if self.x0_range is not None and (self.x0_range[0] < params.x_min
                                          or self.x0_range[1] > params.x_max):
            raise ConfigError(f"x0_range must lie on the track [{params.x_min}, "
                              f"{params.x_max}] m, got {given!r}")  # the cart's: not a field's
        object.__setattr__(self, "potential", canonical_potential(self.potential) or None)
        if self.gamma is not None:  # its range checked above, now whether it applies
            if self.potential is None:
                raise ConfigError(f"gamma={self.gamma!r} is the discount of a shaping "
                                  "potential; pass potential= too, or leave gamma out")
        elif self.potential is not None:
            object.__setattr__(self, "gamma", SHAPING_GAMMA)
        self._check_speeds()

    def _check_speeds(self) -> None:
        """Refuse a cart whose velocity map or speed bound is degenerate in float64.

        ``v' = c v + g V`` must have ``|c| < 1`` as a float (``1 + alpha dt`` rounds to 1 when
        ``|alpha dt|`` is below about 1e-16: the velocity would never decay and the observation
        bounds be infinite), and the speed bound (:attr:`speed_limit`) must be finite.
        """
        c, g = self._velocity_map
        if not abs(c) < 1.0:
            raise ConfigError(
                f"the velocity factor of integrator {self.integrator!r} rounds to {c!r} with "
                f"alpha={self.alpha!r} 1/s and dt={self.dt!r} s: the velocity never decays "
                "in double precision; use a larger |alpha dt|")
        if not (math.isfinite(g) and math.isfinite(self.speed_limit)):
            raise ConfigError(
                f"the cart's speeds are unbounded in double precision (alpha={self.alpha!r}, "
                f"beta={self.beta!r}, dt={self.dt!r}, largest voltage {self.vmax!r} V); "
                "use a smaller beta or smaller voltages")

    def check_transition(self, x: float, v: float, V: float, x_next: float, v_next: float,
                         reward: float, label: str, step: int) -> None:
        """Raise the engines' error for a step whose state or reward is not finite.

        The error is the training engines' :class:`~cartpos.errors.NonFiniteError`
        (:mod:`cartpos.learn.finite_checks`), for the state after the step or the (shaped) reward.
        The environments end the episode there, as training does, rather than return
        ``inf`` or ``nan``; the state is left as it was before the step.
        """
        if math.isfinite(x_next) and math.isfinite(v_next) and math.isfinite(reward):
            return
        kind = (STATE if not (math.isfinite(x_next) and math.isfinite(v_next)) else
                SHAPED if self.potential else REWARD)
        raise transition_error(kind, rollout_where(label, step), reward, x, v, V, x_next,
                               v_next, reward=canonical_reward(self.reward),
                               potential=self.potential or "")

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> EnvSettings:
        """Build the settings from environment keyword arguments, refusing unknown ones."""
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise ConfigError(
                f"unknown environment argument(s) {', '.join(map(repr, unknown))}; allowed: "
                f"{', '.join(names)}"
            )
        return cls(**kwargs)

    def __getstate__(self) -> dict:
        """Pickle the fields only: the derived values (reward closures among them) are rebuilt."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def __setstate__(self, state: dict) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ derived
    @cached_property
    def params(self) -> CartParams:
        """The validated cart."""
        return self.cart

    @cached_property
    def code(self) -> int:
        """Integer code of the integrator (see :data:`cartpos.core.dynamics.INTEGRATORS`)."""
        return integrator_code(self.integrator)

    @cached_property
    def zoh(self) -> tuple[float, float, float, float]:
        """Exact-step coefficients of the cart (:attr:`CartParams.zoh`)."""
        return self.params.zoh

    @cached_property
    def track(self) -> Track:
        """The cart's :class:`~cartpos.core.dynamics.Track`: what its one transition needs."""
        return track_of(self.params, self.integrator)

    @cached_property
    def score(self) -> TransitionFn:
        """The (shaped) reward of one transition (:func:`.vector_rewards.env_reward`)."""
        p = self.params
        return env_reward(self.reward, self.potential, self.gamma, p.x_min, p.x_max)

    @cached_property
    def array_score(self) -> ArrayReward:
        """The (shaped) reward over arrays (:func:`.vector_rewards.env_array_reward`)."""
        p = self.params
        return env_array_reward(self.reward, self.potential, self.gamma, p.x_min, p.x_max)

    @property
    def vmax(self) -> float:
        """Largest voltage magnitude of the set, in V (the continuous action's scale)."""
        return max(abs(v) for v in self.voltages)

    @property
    def n_obs(self) -> int:
        """Length of an observation: 1 (``position``) or 2 (``position-velocity``)."""
        return 1 if self.observation == "position" else 2

    @property
    def render_fps(self) -> float:
        """Frames per second of a real-time rendering: ``1 / dt``."""
        return 1.0 / self.params.dt

    @cached_property
    def _velocity_map(self) -> tuple[float, float]:
        """``(c, g)`` with ``v' = c v + g V`` for the integrator (``|c| < 1`` when stable)."""
        p = self.params
        if self.integrator == "exact":
            return self.zoh[2], self.zoh[3]
        if self.integrator == "paper-code":
            return 1.0 + p.alpha, p.beta
        return 1.0 + p.alpha * p.dt, p.dt * p.beta

    @cached_property
    def start_speed(self) -> float:
        """Largest speed of a start the settings give (``|v0|``, the ends of ``v0_range``), m/s."""
        ends = self.v0_range or ()
        return max([abs(self.params.v0), *map(abs, ends)])

    @cached_property
    def _speed_bounds(self) -> tuple[float, float]:
        """``(bound, start limit)``: see :attr:`speed_limit` and :attr:`start_speed_limit`."""
        p = self.params
        c, g = self._velocity_map
        u = abs(g) * self.vmax
        m = max(self.start_speed, u / (1.0 - abs(c)))
        if c < 0.0:
            return m, m
        z = max(self.start_speed, u)  # the start speed a reset may give
        span = (p.x_max - p.x_min) / p.dt
        bounds = []  # each: max(speed on the track, speed of the step that leaves it)
        for theta in _THETAS:
            a = max(z, (1.0 + c * theta) * u)
            on = math.sqrt(a * a + (2.0 + 1.0 / theta) * u * span)
            bounds.append(max(on, c * on + u))
        w = max(z, span)
        on = {"euler": max(z, c * w + u), "exact": max(w, c * w + u)}.get(self.integrator, w)
        bounds.append(max(on, c * on + u))
        b = min(bounds)
        return (m, m) if m <= b else (b, z)

    @property
    def speed_limit(self) -> float:
        """Largest speed the cart can reach from a legal start, in m/s: ``min(M, B)``.

        With ``v' = c v + g V``, ``|c| < 1``, ``|V| <= vmax`` and ``u = |g| vmax``:

        * ``M = max(S, u / (1 - |c|))`` (``S`` = :attr:`start_speed`): every ``|v| <= M``
          stays within ``M`` (the asymptote of full throttle).
        * ``B``, for ``c >= 0``, the track's bound, for starts within ``Z = max(S, u)``: the
          least of the following, each ``max(W, c W + u)`` with ``W`` a bound on the speed
          while on the track (``L = x_max - x_min``). A step between two positions on
          the track moves the cart by at most ``L``, and by at least ``dt min(v_k, v_k+1)``
          while ``v > 0`` (every integrator: the exact one moves by the integral of a
          velocity monotone between the two), and the step that leaves the track ends at
          most at ``c v + u``.

          - ``W = sqrt(A**2 + (2 + 1/theta) u L / dt)`` with ``A = max(Z, (1 + c theta)
            u)``, for ``theta`` in 1/4, 1/2, 1, 2, 4: ``v_k+1**2 - v_k**2 <= (2 + 1/theta) u
            min(v_k, v_k+1)`` once ``v_k >= theta u``, and from the last step with ``v <
            theta u`` (``v`` then below ``(1 + c theta) u``), or from the start, to the last
            step on the track the cart covers at most ``L`` (a long track);
          - ``W = w = max(Z, L / dt)`` where a step moves by ``dt v_k+1`` (``semi-implicit``,
            ``paper-code``), ``max(Z, c w + u)`` under ``euler`` (it moves by ``dt v_k``),
            ``max(w, c w + u)`` under ``exact`` (a short track).

        ``M`` is reached by full throttle on a long track, ``B`` bounds a short one; either is
        within 2x of what full throttle from one end of the track, from rest or at the
        largest start speed, reaches (a test checks).
        """
        return self._speed_bounds[0]

    @property
    def start_speed_limit(self) -> float:
        """Largest start speed ``reset(options=...)`` may give, in m/s.

        :attr:`speed_limit` when it is ``M`` (any start within ``M`` stays within it), else
        ``Z = max(S, u)``, the start speed the track's bound ``B`` assumes: the constructor's
        start speed, or what one step of full throttle gives from rest.
        """
        return self._speed_bounds[1]

    @property
    def markov_position(self) -> bool:
        """Whether the position alone is a Markov state (the next one depends on x and V only).

        True only when the velocity forgets its past (``c = 0``, e.g. ``paper-code`` with
        ``alpha = -1``) and the position step uses the new velocity (``paper-code``,
        ``semi-implicit``); never under ``euler`` or ``exact``.
        """
        c, _ = self._velocity_map
        return c == 0.0 and self.integrator in ("paper-code", "semi-implicit")

    def threshold_task(self) -> tuple | None:
        """What ``spec.reward_threshold`` depends on (:mod:`cartpos.envs.task_spec`), or None.

        ``(params, integrator, reward, potential, gamma, voltages)``; None for random starts
        or continuous actions, where no one optimum applies.
        """
        if self.x0_range is not None or self.v0_range is not None or \
                self.action_type != "discrete":
            return None
        return (self.params, self.integrator, canonical_reward(self.reward), self.potential,
                self.gamma, self.voltages)

    def warn_hidden_velocity(self) -> None:
        """Warn once per process if the observation hides the velocity.

        The warning points at the user's line: the first caller outside cartpos and
        Gymnasium (``gym.make``, ``make_vec``, a wrapper's constructor are skipped).
        """
        global _hidden_velocity_warned
        if self.observation != "position" or self.markov_position or _hidden_velocity_warned:
            return
        _hidden_velocity_warned = True
        warnings.warn(HIDDEN_VELOCITY_WARNING.format(self.integrator), UserWarning,
                      stacklevel=user_stacklevel())

    @cached_property
    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(low, high)`` of every observation any legal episode can produce.

        The velocity stays within :attr:`speed_limit`; the position leaves the track only on
        the terminating step, which starts on the track and moves the cart by at most
        ``dt M`` (``|xv| M + |xV| vmax`` for ``exact``). Both are widened by a margin for
        floating-point rounding, which accumulates over at most ``1 / (1 - |c|)`` steps.
        """
        p = self.params
        c, _ = self._velocity_map
        slack = 1.0 + 1e-9 + 64.0 * _EPS / (1.0 - abs(c))
        m = self.speed_limit * slack
        if self.integrator == "exact":
            xv, xV, _, _ = self.zoh
            reach = abs(xv) * m + abs(xV) * self.vmax
        else:
            reach = p.dt * m
        reach = reach * slack + 8.0 * _EPS * max(abs(p.x_min), abs(p.x_max), reach)
        low = np.array([p.x_min - reach, -m])[: self.n_obs]
        high = np.array([p.x_max + reach, m])[: self.n_obs]
        return low, high

    @property
    def obs_dtype(self) -> np.dtype:
        """The numpy dtype of observations (:attr:`dtype`)."""
        return np.dtype(self.dtype)

    def observation_space(self) -> spaces.Box:
        """The observation space of one environment (:attr:`dtype`, bounds of every legal run).

        The float64 bounds are rounded to the dtype (rounding is monotone, so an observation
        within them stays within them once rounded too).
        """
        low, high = self.observation_bounds
        dt = self.obs_dtype
        return spaces.Box(low.astype(dt), high.astype(dt), dtype=dt)

    def action_space(self) -> spaces.Space:
        """``Discrete(len(voltages))`` or ``Box(-1, 1, (1,), float32)``."""
        if self.action_type == "discrete":
            return spaces.Discrete(len(self.voltages))
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def start(self, options: dict | None) -> Start:
        """The start of a reset: the settings', or ``options``' for that reset (validated).

        ``options`` may hold ``x0`` (m, on the track) or ``x0_range`` (a ``(low, high)`` pair on
        the track), and ``v0`` (m/s, within :attr:`start_speed_limit`) or ``v0_range``; a fixed
        value may be an array (the vector environment takes one per sub-environment). A key
        left out falls back to the settings (their range, else their fixed value); any other
        key is refused.

        Raises
        ------
        ConfigError
            For options that are not a dict, an unknown key, a value that is not a finite
            number (or array of them), a range that is not ``(low, high)`` with ``low <=
            high``, a fixed value and a range of the same variable, or a start off the track
            or beyond the speed limit. The message names the option and its value.
        """
        p = self.params
        x, v = Start.of(p.x0, self.x0_range), Start.of(p.v0, self.v0_range)
        if options is None:
            return Start(x, v)
        if not isinstance(options, dict):
            raise ConfigError(f"reset options must be a dict, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)
        if unknown:
            raise ConfigError(
                f"unknown reset option(s) {', '.join(map(repr, unknown))}; allowed: "
                f"{', '.join(map(repr, RESET_OPTIONS))}"
            )
        for name in ("x0", "v0"):
            if name in options and f"{name}_range" in options:
                raise ConfigError(f"reset options {name} and {name}_range exclude each other, "
                                  f"got {name}={options[name]!r} and {name}_range="
                                  f"{options[name + '_range']!r}")
        lim = self.start_speed_limit
        if "x0" in options:
            x0 = _start_value("x0", options["x0"])
            if np.any(off_track(x0, p.x_min, p.x_max)):
                raise ConfigError(
                    f"reset option x0 must lie on the track [{p.x_min}, {p.x_max}] m, got "
                    f"{options['x0']!r}"
                )
            x = (x0, None)
        elif "x0_range" in options:
            lo, hi = as_pair("reset option x0_range", options["x0_range"])
            if lo < p.x_min or hi > p.x_max:
                raise ConfigError(f"reset option x0_range must lie on the track [{p.x_min}, "
                                  f"{p.x_max}] m, got {options['x0_range']!r}")
            x = (None, (lo, hi))
        if "v0" in options:
            v0 = _start_value("v0", options["v0"])
            if np.any(np.abs(v0) > lim):
                raise ConfigError(
                    f"reset option v0 must lie within +-{lim:.6g} m/s (the start speeds the "
                    f"observation space allows; pass a larger v0 or v0_range to the "
                    f"constructor), got {options['v0']!r}"
                )
            v = (v0, None)
        elif "v0_range" in options:
            lo, hi = as_pair("reset option v0_range", options["v0_range"])
            if max(abs(lo), abs(hi)) > lim:
                raise ConfigError(
                    f"reset option v0_range must lie within +-{lim:.6g} m/s (the start speeds "
                    f"the observation space allows; pass a larger v0 or v0_range to the "
                    f"constructor), got {options['v0_range']!r}"
                )
            v = (None, (lo, hi))
        return Start(x, v)


@dataclass(frozen=True)
class Start:
    """How a reset places the cart: per variable, a fixed value or a uniform range.

    ``x`` and ``v`` are ``(value, None)`` (a number, or an array of one per sub-environment)
    or ``(None, (low, high))``. :meth:`draw` draws the ranges from a generator, position
    first, so a vector environment's sub-environment draws what a single one would.
    """

    x: tuple[Any, tuple[float, float] | None]
    v: tuple[Any, tuple[float, float] | None]

    @staticmethod
    def of(value: float, bounds: tuple[float, float] | None) -> tuple:
        """``(value, None)`` or, when ``bounds`` is given, ``(None, bounds)``."""
        return (value, None) if bounds is None else (None, bounds)

    @property
    def random(self) -> bool:
        """Whether a reset draws anything."""
        return self.x[1] is not None or self.v[1] is not None

    def draw(self, rng: np.random.Generator) -> tuple[float, float]:
        """One start ``(x0, v0)``: the fixed values, or uniform draws from ``rng`` (x, then v).

        Only for scalar fixed values (the single environment, or one sub-environment).
        """
        x = self.x[0] if self.x[1] is None else float(rng.uniform(*self.x[1]))
        v = self.v[0] if self.v[1] is None else float(rng.uniform(*self.v[1]))
        return x, v


def _start_value(name: str, value) -> Any:
    """``value`` as a float (or a float array), finite, else a :class:`ConfigError`."""
    a = None
    if not isinstance(value, (str, bytes, bool)):
        try:
            a = np.asarray(value)
        except (TypeError, ValueError):
            a = None
    if a is None or a.dtype.kind not in "iuf" or a.ndim > 1:
        raise ConfigError(f"reset option {name} must be a number, got {value!r}") from None
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"reset option {name} must be finite, got {value!r}")
    return float(a) if a.ndim == 0 else a


class CartPositionEnv(gym.Env):
    """Drive a motor-driven cart from rest at ``x0`` to the target ``r``.

    ## Description
    The cart obeys ``x'' = alpha x' + beta V`` (the paper's equation 2), stepped every ``dt``
    seconds by one of the integrators of :mod:`cartpos.core.dynamics`. The agent picks the motor
    voltage ``V`` at each step.

    ## Action Space
    ``discrete`` (default): ``Discrete(len(voltages))``; action ``i`` applies ``voltages[i]``.
    With the default voltages (the integers -5..5) action ``i`` means ``V = i - 5``.
    ``continuous``: ``Box(-1, 1, (1,), float32)``, scaled to ``V = a * vmax`` volts (``vmax`` =
    the largest absolute voltage of the set, 5 V by default). As in Pendulum, an action
    outside ``[-1, 1]`` is clipped to it (a non-finite one is refused).

    ## Observation Space
    | observation           | shape | entries | bounds                        | unit   |
    |-----------------------|-------|---------|-------------------------------|--------|
    | ``position`` (paper)  | (1,)  | x       | ``x_min - D .. x_max + D``    | m      |
    | ``position-velocity`` | (2,)  | x, v    | as x; ``v`` within ``+-M``    | m, m/s |

    ``M`` (:attr:`EnvSettings.speed_limit`) bounds the speed of every legal run and ``D`` the
    overshoot of the terminating step (:attr:`EnvSettings.observation_bounds`), so every
    observation lies in the space whatever the parameters. ``dtype`` is ``float64`` (default
    of ``cartpos/CartPosition-v0``) or ``float32`` (default of ``cartpos/CartPositionVel-v0``).

    .. warning::
       The ``position`` observation, the paper's and the default of
       ``cartpos/CartPosition-v0``, hides the velocity: under ``euler`` (the default) and
       ``exact`` the next position depends on it, so ``[0.]`` is observed after V = +5 and
       after V = -5 while the cart moves at +-10 m/s. The task is then partially observed;
       the environment warns once on construction. ``cartpos/CartPositionVel-v0``
       (``observation="position-velocity"``, float32) is the Markov version.

    ## Rewards
    The reward of the transition, :func:`cartpos.rewards.transition_reward`; the built-in ones
    score the position *after* the step: ``quadratic`` (R1), ``tent`` (R2), ``sparse`` (R3).
    Expressions and user functions run compiled (the training engine's bits). With
    ``potential=Phi``: ``reward + gamma Phi(x', v') - Phi(x, v)``, ``Phi = 0`` once off the
    track (potential-based shaping, :mod:`cartpos.rewards.potential`).

    ## Starting State
    ``x = x0``, ``v = v0`` (rest at 0 by default, the paper's start). ``x0_range=(low, high)``
    / ``v0_range=(low, high)`` (arguments of ``gym.make``) draw the start of every reset,
    autoreset included, uniformly from ``self.np_random`` instead, the position first.
    ``reset(options=...)`` overrides them for that reset: ``x0`` / ``v0`` fix a value,
    ``x0_range`` / ``v0_range`` draw from a range; every option is validated (one-line
    :class:`~cartpos.errors.ConfigError`) and unknown keys are refused. The dynamics are
    deterministic: ``seed`` seeds ``self.np_random``, which only the start draws use.

    ## Episode End
    * Termination: the position leaves ``[x_min, x_max]`` (``[-10, 20]`` m by default).
    * Truncation: the spec's ``TimeLimit`` after ``max_episode_steps`` steps (50, as
      registered; ``gym.make(..., max_episode_steps=N)`` changes it), or the environment's own
      ``horizon`` if one is given.
    * A step after termination warns once (as CartPole) and keeps integrating.
    * A step whose state after it or whose (shaped) reward is not finite (``expr:1/0``, a
      potential ``1/0``, a cart whose state overflows) raises the training engines'
      one-line :class:`~cartpos.errors.NonFiniteError` (:mod:`cartpos.learn.finite_checks`) and
      leaves the state as it was: the environment never returns ``inf`` or ``nan``.

    ## Info
    ``velocity`` (m/s), ``voltage`` (V) applied, ``time`` (s), ``step`` (int).

    ## Rendering
    ``rgb_array``: the track, the target (green) and the cart (blue; red, past the end of the
    track, once it has left it). ``ansi``: one text line. ``metadata["render_fps"]`` is
    ``1 / dt``.

    ## Arguments
    ``reward="sparse"``, ``integrator="euler"``, any :class:`~cartpos.core.dynamics.CartParams`
    field (``alpha``, ``beta``, ``target``, ``x_min``, ``x_max``, ``dt``, ``x0``, ``v0``),
    ``horizon=None``, ``voltages=None`` (the integers -5..5), ``observation="position"``,
    ``action_type="discrete"``, ``render_mode=None | "rgb_array" | "ansi"``,
    ``x0_range=None``, ``v0_range=None``, ``dtype="float64"``, ``potential=None``,
    ``gamma=None`` (with a potential: its discount, default 0.9); see :class:`EnvSettings`.

    Examples
    --------
    >>> import gymnasium as gym, cartpos
    >>> env = gym.make("cartpos/CartPosition-v0", integrator="paper-code", reward="sparse")
    >>> env.spec.max_episode_steps
    50
    >>> obs, info = env.reset(seed=0)
    >>> obs, r, terminated, truncated, info = env.step(10)   # V = +5
    >>> float(obs[0]), r, info["velocity"]
    (10.0, 5.0, 50.0)
    """

    metadata: ClassVar[dict] = {"render_modes": list(RENDER_MODES), "render_fps": 5}
    _spec: TaskSpec | None = None

    @property
    def spec(self) -> TaskSpec | None:  # type: ignore[override]
        """The spec ``gymnasium.make`` gave, its ``reward_threshold`` this task's.

        (:mod:`cartpos.envs.task_spec`: 90% of the proven optimum over the spec's
        ``max_episode_steps`` or the own ``horizon``; None where none applies.)
        """
        return self._spec

    @spec.setter
    def spec(self, value) -> None:
        self._spec = task_spec(value, self.settings.threshold_task(), self.horizon, True)

    def __init__(self, reward: str = "sparse", integrator: str = DEFAULT_INTEGRATOR,
                 **kwargs: Any) -> None:
        super().__init__()
        s = EnvSettings.from_kwargs(reward=reward, integrator=integrator, **kwargs)
        self.settings = s
        self.params = s.params
        self.integrator = s.integrator
        self.reward_name = s.reward
        self.horizon = s.horizon
        self.voltages = s.voltages
        self.vmax = s.vmax
        self.observation = s.observation
        self.action_type = s.action_type
        self.render_mode = s.render_mode
        self.metadata = {**type(self).metadata, "render_fps": s.render_fps}
        self.observation_space = s.observation_space()
        self.action_space = s.action_space()
        self._track = s.track
        self._dtype = s.obs_dtype
        self._x, self._v, self._k = self.params.x0, self.params.v0, 0
        self._ended = self._warned = False
        s.warn_hidden_velocity()

    def _obs(self) -> np.ndarray:
        if self.observation == "position":
            return np.array([self._x], dtype=self._dtype)
        return np.array([self._x, self._v], dtype=self._dtype)

    def _info(self, V: float) -> dict:
        return {"velocity": self._v, "voltage": V, "time": self._k * self.params.dt,
                "step": self._k}

    def voltage_of(self, action) -> float:
        """Voltage (V) that ``action`` applies (a continuous action is clipped to [-1, 1]).

        Raises
        ------
        ConfigError
            If a discrete action is not in the action space, or a continuous one is not a
            single finite number.
        """
        if isinstance(action, (bool, np.bool_)) or (
                isinstance(action, np.ndarray) and action.dtype == np.bool_):
            raise ConfigError(f"action {action!r} is a bool, not an action of "
                              f"{self.action_space}")
        if self.action_type == "discrete":
            if not self.action_space.contains(action):
                raise ConfigError(f"action {action!r} is not in {self.action_space}")
            return self.voltages[int(action)]
        try:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            a = np.empty(0)
        if a.size != 1 or not math.isfinite(a[0]):
            raise ConfigError(f"action {action!r} must be one finite number (clipped to "
                              "[-1, 1])")
        return float(np.clip(a[0], -1.0, 1.0)) * self.vmax

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (see Starting State); returns ``(observation, info)``.

        Raises
        ------
        ConfigError
            For a malformed option (:meth:`EnvSettings.start`), or an array ``x0`` / ``v0``
            (one environment has one start; the vector environment takes arrays).
        """
        start = self.settings.start(options)
        for name, (value, _) in (("x0", start.x), ("v0", start.v)):
            if np.ndim(value):
                raise ConfigError(f"reset option {name} must be one number for a single "
                                  f"environment, got an array of shape {np.shape(value)}")
        super().reset(seed=seed)
        x0, v0 = start.draw(self.np_random)
        self._x, self._v, self._k = float(x0), float(v0), 0
        self._ended = self._warned = False
        return self._obs(), self._info(0.0)

    def step(self, action):
        """Apply ``action`` for ``dt`` seconds; returns the Gymnasium 5-tuple."""
        V = self.voltage_of(action)
        if self._ended and not self._warned:
            logger.warn(STEP_AFTER_END_WARNING)
            self._warned = True
        p = self.params
        xb, vb = self._x, self._v
        x, v, out = transition(self._track, xb, vb, V)
        reward = float(self.settings.score(xb, vb, V, x, v, p.target, p.dt))
        self.settings.check_transition(xb, vb, V, x, v, reward, "the environment",
                                       self._k + 1)
        self._x, self._v = x, v
        self._k += 1
        terminated = bool(out)
        truncated = bool(self.horizon is not None and self._k >= self.horizon
                         and not terminated)
        self._ended = self._ended or terminated or truncated
        return self._obs(), reward, terminated, truncated, self._info(V)

    def render(self):
        """Draw the track, the cart and the target (``rgb_array``) or a text line (``ansi``)."""
        if self.render_mode == "ansi":
            return render_ansi(self.params, self._x, self._v, self._k)
        if self.render_mode == "rgb_array":
            return render_rgb(self.params, self._x)
        return None


# ---------------------------------------------------------------------------- rendering
def _frac(params: CartParams, x: float) -> float:
    """Where ``x`` lies along the track, clamped to [0, 1]."""
    return (min(max(x, params.x_min), params.x_max) - params.x_min) / (
        params.x_max - params.x_min)


def render_ansi(params: CartParams, x: float, v: float, k: int, width: int = 61) -> str:
    """One text line: ``#`` the cart, ``|`` the target; ``<`` / ``>`` past a track end."""
    line = ["-"] * width
    line[round(_frac(params, params.target) * (width - 1))] = "|"
    line[round(_frac(params, x) * (width - 1))] = "#"
    left, right = ("<" if x < params.x_min else "["), (">" if x > params.x_max else "]")
    off = "  OFF TRACK" if off_track(x, params.x_min, params.x_max) else ""
    return (f"{left}{''.join(line)}{right} x={x:+.3f} m v={v:+.3f} m/s "
            f"t={k * params.dt:.2f} s{off}")


CART_COLOUR = (30, 90, 200)
OFF_TRACK_COLOUR = (200, 30, 30)
TARGET_COLOUR = (0, 160, 0)


def render_rgb(params: CartParams, x: float, width: int = 600, height: int = 120) -> np.ndarray:
    """An RGB frame (``height x width x 3`` uint8) of the track, the target and the cart.

    The track spans the frame less a margin of 40 px each side; a cart that has left the track
    is drawn red in the margin past the end it left by, with an arrow pointing outwards.
    """
    img = np.full((height, width, 3), 255, dtype=np.uint8)
    margin, half = 40, 14
    track_y = int(height * 0.75)
    img[track_y:track_y + 3, margin:width - margin] = (60, 60, 60)
    span = width - 2 * margin
    tx = margin + round(_frac(params, params.target) * span)
    img[10:track_y, max(tx - 1, 0):tx + 2] = TARGET_COLOUR
    top = track_y - 26
    if params.x_min <= x <= params.x_max:
        cx = margin + round(_frac(params, x) * span)
        img[top:track_y, max(cx - half, 0):min(cx + half, width)] = CART_COLOUR
        return img
    out_right = x > params.x_max
    cx = width - margin // 2 if out_right else margin // 2
    img[top:track_y, max(cx - half // 2, 0):min(cx + half // 2, width)] = OFF_TRACK_COLOUR
    for i in range(8):  # an arrow head pointing off the track, above the cart
        col = cx + i if out_right else cx - i
        img[top - 12 - (8 - i):top - 12 + (8 - i), col] = OFF_TRACK_COLOUR
    return img


def register() -> None:
    """Register :data:`ENV_ID` and :data:`ENV_VEL_ID` with Gymnasium (on ``import cartpos``).

    The specs carry the time limit (``max_episode_steps = 50``, applied by ``TimeLimit``) and
    the native vector environment (``vectorization_mode="vector_entry_point"``) and
    :data:`REWARD_THRESHOLD`, the threshold of the registered defaults' task (a made
    environment's spec gives its own task's, :mod:`cartpos.envs.task_spec`); :data:`ENV_VEL_ID`
    also its keyword arguments (:data:`VEL_ID_KWARGS`).
    """
    if ENV_ID not in gym.envs.registry:
        gym.register(id=ENV_ID, entry_point="cartpos.envs.env:CartPositionEnv",
                     vector_entry_point="cartpos.envs.vector_env:CartPositionVectorEnv",
                     max_episode_steps=MAX_EPISODE_STEPS, reward_threshold=REWARD_THRESHOLD)
    if ENV_VEL_ID not in gym.envs.registry:
        gym.register(id=ENV_VEL_ID, entry_point="cartpos.envs.env:CartPositionEnv",
                     vector_entry_point="cartpos.envs.vector_env:CartPositionVectorEnv",
                     max_episode_steps=MAX_EPISODE_STEPS, reward_threshold=REWARD_THRESHOLD,
                     kwargs=dict(VEL_ID_KWARGS))

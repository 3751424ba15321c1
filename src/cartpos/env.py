"""The Gymnasium environment: a thin shell over the dynamics and the rewards.

:class:`EnvSettings` validates the environment's arguments once and derives what both the
single environment (:class:`CartPositionEnv`) and the native vector environment
(:class:`cartpos.vector_env.CartPositionVectorEnv`) need: the cart, the action set, the
observation bounds, the render rate. The two environments take the very same keyword
arguments because both pass them to :class:`EnvSettings`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import logger, spaces

from cartpos.agents.keying import OBSERVATIONS
from cartpos.config import voltage_grid
from cartpos.dynamics import (
    DEFAULT_INTEGRATOR,
    CartFields,
    CartParams,
    advance,
    check_stable,
    integrator_code,
)
from cartpos.errors import ConfigError, ParameterError, check_choice
from cartpos.rewards import TransitionFn, transition_reward
from cartpos.rewards.potential import canonical_potential
from cartpos.validate import as_float, as_voltages
from cartpos.vector_rewards import ArrayReward, env_array_reward, env_reward

ENV_ID = "cartpos/CartPosition-v0"

MAX_EPISODE_STEPS = 50
"""The time limit registered on the spec (the paper's 50 steps per round)."""

ACTION_TYPES = ("discrete", "continuous")

RENDER_MODES = ("rgb_array", "ansi")

RESET_OPTIONS = ("x0", "v0")
"""Keys ``reset(options=...)`` accepts: the start position (m) and velocity (m/s)."""

STEP_AFTER_END_WARNING = (
    "You are calling 'step()' even though this environment has already returned "
    "terminated = True (or truncated = True at its own horizon). You should always call "
    "'reset()' once you receive 'terminated = True' -- any further steps are undefined "
    "behavior."
)
"""Gymnasium's (CartPole's) warning for a step after the episode ended."""

_EPS = float(np.finfo(np.float64).eps)


def voltage_set(values) -> tuple[float, ...]:
    """Validate an action set of voltages (V); ``None`` gives the integers -5..5.

    Raises
    ------
    ConfigError
        If ``values`` is not a sequence of numbers, holds fewer than two, a repeated or a
        non-finite value, or only zeros; the message names ``voltages`` and the value.
    """
    if values is None:
        return voltage_grid()
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ConfigError(f"voltages must be a sequence of numbers (V), got {values!r}")
    volts = tuple(as_float("every entry of voltages", v) + 0.0 for v in values)
    if volts and not any(volts):
        raise ConfigError(f"voltages must include a nonzero voltage, got {volts!r}")
    seen: set[float] = set()
    for v in volts:
        if v in seen:
            raise ConfigError(f"voltages must be distinct, got {v!r} twice in {volts!r}")
        seen.add(v)
    return as_voltages(volts)


@dataclass(frozen=True)
class EnvSettings(CartFields):
    """The validated arguments of the cart environments (single and vector).

    Parameters
    ----------
    alpha, beta, target, x_min, x_max, dt, x0, v0 : float
        The cart (:class:`~cartpos.dynamics.CartParams`, SI units). ``target`` must lie on the
        track ``[x_min, x_max]``.
    reward : str
        ``quadratic`` (R1), ``tent`` (R2), ``sparse`` (R3), an alias ``R1``..``R3``, a
        registered name or ``"module:function"`` (see :mod:`cartpos.rewards`).
    integrator : str
        One of :data:`cartpos.dynamics.INTEGRATORS` (default
        :data:`~cartpos.dynamics.DEFAULT_INTEGRATOR`, ``euler``); must be stable for the cart.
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
    gamma : float
        Discount of the shaping term, in [0, 1] (default the paper's 0.9); used only with a
        ``potential`` (give the agent's own discount).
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
    gamma: float = 0.9
    potential: str | None = None

    def __post_init__(self) -> None:
        params = self.params  # validates the cart fields
        if not params.x_min <= params.target <= params.x_max:
            raise ParameterError(
                f"target must lie on the track [{params.x_min}, {params.x_max}], got "
                f"{params.target!r}"
            )
        integrator_code(self.integrator)  # refuses an unknown integrator
        check_stable(self.integrator, params)
        transition_reward(self.reward)  # refuses unknown rewards now, not at the first step
        h = self.horizon
        if h is not None and (isinstance(h, bool) or not isinstance(h, (int, np.integer))
                              or h < 1):
            raise ConfigError(f"horizon must be a positive integer or None, got {h!r}")
        object.__setattr__(self, "horizon", None if h is None else int(h))
        object.__setattr__(self, "voltages", voltage_set(self.voltages))
        check_choice("observation", self.observation, OBSERVATIONS)
        check_choice("action type", self.action_type, ACTION_TYPES)
        if self.render_mode is not None:
            check_choice("render mode", self.render_mode, RENDER_MODES)
        gamma = as_float("gamma", self.gamma)
        if not 0.0 <= gamma <= 1.0:
            raise ConfigError(f"gamma must lie in [0, 1], got {self.gamma!r}")
        object.__setattr__(self, "gamma", gamma)
        object.__setattr__(self, "potential", canonical_potential(self.potential) or None)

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
        """Integer code of the integrator (see :data:`cartpos.dynamics.INTEGRATORS`)."""
        return integrator_code(self.integrator)

    @cached_property
    def zoh(self) -> tuple[float, float, float, float]:
        """Exact-step coefficients of the cart (:attr:`CartParams.zoh`)."""
        return self.params.zoh

    @cached_property
    def score(self) -> TransitionFn:
        """The (shaped) reward of one transition (:func:`cartpos.vector_rewards.env_reward`)."""
        p = self.params
        return env_reward(self.reward, self.potential, self.gamma, p.x_min, p.x_max)

    @cached_property
    def array_score(self) -> ArrayReward:
        """The (shaped) reward over arrays (:func:`cartpos.vector_rewards.env_array_reward`)."""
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
    def speed_limit(self) -> float:
        """Largest speed the cart can reach from a legal start, in m/s.

        With ``v' = c v + g V``, ``|c| < 1`` and ``|V| <= vmax``, every ``|v| <= M`` with
        ``M = max(|v0|, |g| vmax / (1 - |c|))`` stays within ``M``. A start velocity given to
        ``reset(options=...)`` must lie within this bound.
        """
        c, g = self._velocity_map
        return max(abs(self.params.v0), abs(g) * self.vmax / (1.0 - abs(c)))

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

    def observation_space(self) -> spaces.Box:
        """The observation space of one environment (float64, bounds of every legal run)."""
        low, high = self.observation_bounds
        return spaces.Box(low, high, dtype=np.float64)

    def action_space(self) -> spaces.Space:
        """``Discrete(len(voltages))`` or ``Box(-1, 1, (1,), float32)``."""
        if self.action_type == "discrete":
            return spaces.Discrete(len(self.voltages))
        return spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def start(self, options: dict | None) -> tuple[Any, Any]:
        """The start ``(x0, v0)`` of a reset: the settings', or ``options``' (validated).

        ``options`` may hold ``x0`` (m, on the track) and ``v0`` (m/s, within
        :attr:`speed_limit`), as numbers or arrays; any other key is refused.
        """
        p = self.params
        if options is None:
            return p.x0, p.v0
        if not isinstance(options, dict):
            raise ConfigError(f"reset options must be a dict, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ConfigError(
                f"unknown reset option(s) {', '.join(map(repr, unknown))}; allowed: "
                f"{', '.join(map(repr, RESET_OPTIONS))}"
            )
        x0 = _start_value("x0", options.get("x0", p.x0))
        v0 = _start_value("v0", options.get("v0", p.v0))
        if np.any((x0 < p.x_min) | (x0 > p.x_max)):
            raise ConfigError(
                f"reset option x0 must lie on the track [{p.x_min}, {p.x_max}] m, got "
                f"{options['x0']!r}"
            )
        if np.any(np.abs(v0) > self.speed_limit):
            raise ConfigError(
                f"reset option v0 must lie within +-{self.speed_limit:.6g} m/s (the speed "
                f"bound of the observation space; pass a larger v0 to the constructor), got "
                f"{options['v0']!r}"
            )
        return x0, v0


def _start_value(name: str, value) -> Any:
    """``value`` as a float (or a float array), finite, else a :class:`ConfigError`."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"reset option {name} must be a number, got {value!r}") from None
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"reset option {name} must be finite, got {value!r}")
    return float(a) if a.ndim == 0 else a


class CartPositionEnv(gym.Env):
    """Drive a motor-driven cart from rest at ``x0`` to the target ``r``.

    ## Description
    The cart obeys ``x'' = alpha x' + beta V`` (the paper's equation 2), stepped every ``dt``
    seconds by one of the integrators of :mod:`cartpos.dynamics`. The agent picks the motor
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
    observation lies in the space whatever the parameters.

    ## Rewards
    The reward of the transition, :func:`cartpos.rewards.transition_reward`; the built-in ones
    score the position *after* the step: ``quadratic`` (R1), ``tent`` (R2), ``sparse`` (R3).
    Expressions and user functions run compiled (the training engine's bits). With
    ``potential=Phi``: ``reward + gamma Phi(x', v') - Phi(x, v)``, ``Phi = 0`` once off the
    track (potential-based shaping, :mod:`cartpos.rewards.potential`).

    ## Starting State
    ``x = x0``, ``v = v0`` (rest at 0 by default), or the validated ``x0`` / ``v0`` of
    ``reset(options={"x0": ..., "v0": ...})`` for that episode; unknown option keys are
    refused. The task is deterministic: ``seed`` only seeds ``self.np_random``.

    ## Episode End
    * Termination: the position leaves ``[x_min, x_max]`` (``[-10, 20]`` m by default).
    * Truncation: the spec's ``TimeLimit`` after ``max_episode_steps`` steps (50, as
      registered; ``gym.make(..., max_episode_steps=N)`` changes it), or the environment's own
      ``horizon`` if one is given.
    * A step after termination warns once (as CartPole) and keeps integrating.

    ## Info
    ``velocity`` (m/s), ``voltage`` (V) applied, ``time`` (s), ``step`` (int).

    ## Rendering
    ``rgb_array``: the track, the target (green) and the cart (blue; red, past the end of the
    track, once it has left it). ``ansi``: one text line. ``metadata["render_fps"]`` is
    ``1 / dt``.

    ## Arguments
    ``reward="sparse"``, ``integrator="euler"``, any :class:`~cartpos.dynamics.CartParams`
    field (``alpha``, ``beta``, ``target``, ``x_min``, ``x_max``, ``dt``, ``x0``, ``v0``),
    ``horizon=None``, ``voltages=None`` (the integers -5..5), ``observation="position"``,
    ``action_type="discrete"``, ``render_mode=None | "rgb_array" | "ansi"``, ``gamma=0.9``,
    ``potential=None``; see
    :class:`EnvSettings`.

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
        self._code, self._zoh = s.code, s.zoh
        self._x, self._v, self._k = self.params.x0, self.params.v0, 0
        self._ended = self._warned = False

    def _obs(self) -> np.ndarray:
        if self.observation == "position":
            return np.array([self._x], dtype=np.float64)
        return np.array([self._x, self._v], dtype=np.float64)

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
        """Put the cart at ``(x0, v0)`` (or ``options``'); returns ``(observation, info)``."""
        super().reset(seed=seed)
        x0, v0 = self.settings.start(options)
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
        self._x, self._v = advance(self._code, self._x, self._v, V, p.dt, p.alpha, p.beta,
                                   *self._zoh)
        self._k += 1
        reward = float(self.settings.score(xb, vb, V, self._x, self._v, p.target, p.dt))
        terminated = bool(self._x < p.x_min or self._x > p.x_max)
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
    off = "  OFF TRACK" if x < params.x_min or x > params.x_max else ""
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
    """Register :data:`ENV_ID` with Gymnasium (done on ``import cartpos``).

    The spec carries the time limit (``max_episode_steps = 50``, applied by ``TimeLimit``) and
    the native vector environment (``vectorization_mode="vector_entry_point"``).
    """
    if ENV_ID not in gym.envs.registry:
        gym.register(id=ENV_ID, entry_point="cartpos.env:CartPositionEnv",
                     vector_entry_point="cartpos.vector_env:CartPositionVectorEnv",
                     max_episode_steps=MAX_EPISODE_STEPS)

"""The Gymnasium environment: a thin shell over the dynamics and the rewards."""

from __future__ import annotations

import math
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cartpos.agents.keying import OBSERVATIONS
from cartpos.config import voltage_grid
from cartpos.dynamics import CartParams, advance, check_stable, integrator_code
from cartpos.errors import ConfigError, check_choice
from cartpos.rewards import transition_reward

ENV_ID = "cartpos/CartPosition-v0"

ACTION_TYPES = ("discrete", "continuous")


class CartPositionEnv(gym.Env):
    """Drive a motor-driven cart from rest at ``x0`` to the target ``r``.

    ## Description
    The cart obeys ``x'' = alpha x' + beta V`` (the paper's equation 2), stepped every ``dt``
    seconds by one of the integrators of :mod:`cartpos.dynamics`. The agent picks the motor
    voltage ``V`` at each step.

    ## Action Space
    ``discrete`` (default): ``Discrete(len(voltages))``; action ``i`` applies ``voltages[i]``.
    With the default voltages (the integers -5..5) action ``i`` means ``V = i - 5``.
    ``continuous``: ``Box(-1, 1, (1,))``, scaled to ``V = a * vmax`` volts (``vmax`` = the
    largest absolute voltage of the set, 5 V by default).

    ## Observation Space
    | observation           | shape | entries | bounds                                   | unit   |
    |-----------------------|-------|---------|------------------------------------------|--------|
    | ``position`` (paper)  | (1,)  | x       | ``x_min - 10 L .. x_max + 10 L``         | m      |
    | ``position-velocity`` | (2,)  | x, v    | as x; ``v`` within ``+-10 L / dt``       | m, m/s |

    ``L = x_max - x_min``. The space is wider than the track because the terminating step
    may leave it.

    ## Rewards
    ``reward(x', r)`` of the position *after* the step: ``quadratic`` (R1), ``tent`` (R2),
    ``sparse`` (R3), a registered name, or ``"module:function"``. See :mod:`cartpos.rewards`.

    ## Starting State
    Always ``x = x0``, ``v = v0`` (rest at 0 by default): the task is deterministic. ``reset``
    takes a ``seed`` only to seed ``self.np_random`` for the Gymnasium contract.

    ## Episode End
    * Termination: the position leaves ``[x_min, x_max]`` (``[-10, 20]`` m by default).
    * Truncation: ``horizon`` steps have passed (50 by default).

    ## Info
    ``velocity`` (m/s), ``voltage`` (V) applied, ``time`` (s), ``step`` (int).

    ## Arguments
    ``reward="sparse"``, ``integrator="euler"``, any :class:`~cartpos.dynamics.CartParams`
    field (``alpha``, ``beta``, ``target``, ``x_min``, ``x_max``, ``dt``, ``x0``, ``v0``),
    ``horizon=50``, ``voltages=None`` (the integers -5..5), ``observation="position"``,
    ``action_type="discrete"``, ``render_mode=None | "rgb_array" | "ansi"``.

    Examples
    --------
    >>> import gymnasium as gym, cartpos
    >>> env = gym.make("cartpos/CartPosition-v0", integrator="paper-code", reward="sparse")
    >>> obs, info = env.reset(seed=0)
    >>> obs, r, terminated, truncated, info = env.step(10)   # V = +5
    >>> float(obs[0]), r, info["velocity"]
    (10.0, 5.0, 50.0)
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array", "ansi"], "render_fps": 5}

    def __init__(
        self,
        reward: str = "sparse",
        integrator: str = "euler",
        *,
        alpha: float = -1.0,
        beta: float = 10.0,
        target: float = 10.0,
        x_min: float = -10.0,
        x_max: float = 20.0,
        dt: float = 0.2,
        x0: float = 0.0,
        v0: float = 0.0,
        horizon: int = 50,
        voltages=None,
        observation: str = "position",
        action_type: str = "discrete",
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        self.params = CartParams(alpha=alpha, beta=beta, target=target, x_min=x_min,
                                 x_max=x_max, dt=dt, x0=x0, v0=v0)
        check_stable(integrator, self.params)
        self.integrator = integrator
        self._code = integrator_code(integrator)
        self._zoh = self.params.zoh
        self.reward_name = reward
        self._reward = transition_reward(reward)
        check_choice("observation", observation, OBSERVATIONS)
        check_choice("action type", action_type, ACTION_TYPES)
        if int(horizon) != horizon or horizon < 1:
            raise ConfigError(f"horizon must be a positive integer, got {horizon!r}")
        self.horizon = int(horizon)
        self.voltages = tuple(float(v) for v in (voltages if voltages is not None
                                                 else voltage_grid()))
        if len(self.voltages) < 2 or not all(math.isfinite(v) for v in self.voltages):
            raise ConfigError(f"voltages must be at least two finite values, got "
                              f"{self.voltages!r}")
        self.vmax = max(abs(v) for v in self.voltages)
        self.observation = observation
        self.action_type = action_type
        if render_mode is not None:
            check_choice("render mode", render_mode, self.metadata["render_modes"])
        self.render_mode = render_mode
        # Generous finite bounds: the terminating step may overshoot the track.
        span = 10.0 * (self.params.x_max - self.params.x_min)
        lo = [self.params.x_min - span, -span / self.params.dt]
        hi = [self.params.x_max + span, span / self.params.dt]
        n_obs = 1 if observation == "position" else 2
        self.observation_space = spaces.Box(np.array(lo[:n_obs]), np.array(hi[:n_obs]),
                                            dtype=np.float64)
        if action_type == "discrete":
            self.action_space = spaces.Discrete(len(self.voltages))
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._x, self._v, self._k = self.params.x0, self.params.v0, 0

    def _obs(self) -> np.ndarray:
        if self.observation == "position":
            return np.array([self._x], dtype=np.float64)
        return np.array([self._x, self._v], dtype=np.float64)

    def _info(self, V: float) -> dict:
        return {"velocity": self._v, "voltage": V, "time": self._k * self.params.dt,
                "step": self._k}

    def voltage_of(self, action) -> float:
        """Voltage (V) that ``action`` applies."""
        if self.action_type == "discrete":
            return self.voltages[int(action)]
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        return a * self.vmax

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Put the cart at rest at ``x0``; returns ``(observation, info)``."""
        super().reset(seed=seed)
        self._x, self._v, self._k = self.params.x0, self.params.v0, 0
        return self._obs(), self._info(0.0)

    def step(self, action):
        """Apply ``action`` for ``dt`` seconds; returns the Gymnasium 5-tuple."""
        if not self.action_space.contains(
            action if self.action_type == "discrete" else np.asarray(action, dtype=np.float32)
        ):
            raise ConfigError(f"action {action!r} is not in {self.action_space}")
        V = self.voltage_of(action)
        p = self.params
        xb, vb = self._x, self._v
        self._x, self._v = advance(self._code, self._x, self._v, V, p.dt, p.alpha, p.beta,
                                   *self._zoh)
        self._k += 1
        reward = float(self._reward(xb, vb, V, self._x, self._v, p.target, p.dt))
        terminated = bool(self._x < p.x_min or self._x > p.x_max)
        truncated = bool(self._k >= self.horizon and not terminated)
        return self._obs(), reward, terminated, truncated, self._info(V)

    def render(self):
        """Draw the track, the cart and the target (``rgb_array``) or a text line (``ansi``)."""
        if self.render_mode == "ansi":
            return self._render_ansi()
        if self.render_mode == "rgb_array":
            return self._render_rgb()
        return None

    def _frac(self, x: float) -> float:
        p = self.params
        return (min(max(x, p.x_min), p.x_max) - p.x_min) / (p.x_max - p.x_min)

    def _render_ansi(self, width: int = 61) -> str:
        line = ["-"] * width
        line[round(self._frac(self.params.target) * (width - 1))] = "|"
        line[round(self._frac(self._x) * (width - 1))] = "#"
        return (f"[{''.join(line)}] x={self._x:+.3f} m v={self._v:+.3f} m/s "
                f"t={self._k * self.params.dt:.2f} s")

    def _render_rgb(self, width: int = 600, height: int = 120) -> np.ndarray:
        img = np.full((height, width, 3), 255, dtype=np.uint8)
        track_y = int(height * 0.75)
        img[track_y:track_y + 3, 10:width - 10] = (60, 60, 60)
        span = width - 20
        tx = 10 + round(self._frac(self.params.target) * span)
        img[10:track_y, max(tx - 1, 0):tx + 2] = (0, 160, 0)
        cx = 10 + round(self._frac(self._x) * span)
        half = 14
        img[track_y - 26:track_y, max(cx - half, 0):min(cx + half, width)] = (30, 90, 200)
        return img


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (done on ``import cartpos``)."""
    if ENV_ID not in gym.envs.registry:
        gym.register(id=ENV_ID, entry_point="cartpos.env:CartPositionEnv",
                     max_episode_steps=None)

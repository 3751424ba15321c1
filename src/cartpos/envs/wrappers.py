"""Gymnasium wrappers for learning agents: observations scaled to order one.

Networks learn poorly on raw positions of order 10 m and speeds of order 50 m/s.
:class:`ScaleObservation` (one environment) and :class:`VectorScaleObservation` (a vector
environment, such as ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``)
feed them

    ``(x - r) / L`` and ``v dt / L``, with ``L = x_max - x_min``,

the distance to the target in track lengths and the step's travel in track lengths: within
about ``[-1, 1]`` for every cart. The map is affine with positive scales, so the wrapped
observation space is the image of the environment's (finite, tight bounds) and keeps its
dtype. It is the map the deep agents use (:class:`cartpos.deep.ObservationScaler`).

Examples
--------
>>> import gymnasium as gym, cartpos
>>> from cartpos.envs.wrappers import ScaleObservation
>>> env = ScaleObservation(gym.make("cartpos/CartPositionVel-v0"))
>>> obs, _ = env.reset(seed=0)
>>> obs.tolist(), obs.dtype.name          # (0 - 10) / 30, 0
([-0.3333333432674408, 0.0], 'float32')
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from cartpos.envs.env import EnvSettings
from cartpos.errors import ConfigError


def observation_scaling(settings: EnvSettings) -> tuple[np.ndarray, np.ndarray]:
    """``(center, scale)`` of the cart's observations: ``(r, 0)`` and ``(L, L / dt)``.

    Parameters
    ----------
    settings : EnvSettings
        The environment's settings (``env.unwrapped.settings``).

    Returns
    -------
    center, scale : numpy.ndarray
        float64 arrays of the observation's length (1 or 2); the scaled observation is
        ``(obs - center) / scale``.
    """
    p = settings.params
    span = p.x_max - p.x_min
    n = settings.n_obs
    return np.array([p.target, 0.0][:n]), np.array([span, span / p.dt][:n])


def _settings_of(env: gym.Env | VectorEnv) -> EnvSettings:
    settings = getattr(env.unwrapped, "settings", None)
    if not isinstance(settings, EnvSettings):
        raise ConfigError(f"the observation scaling needs a cartpos environment, got {env!r}")
    return settings


class _Scaler:
    """The affine map of :func:`observation_scaling` in the environment's dtype."""

    def __init__(self, settings: EnvSettings) -> None:
        self.center, self.scale = observation_scaling(settings)
        self.dtype = settings.obs_dtype

    def __call__(self, obs: Any) -> np.ndarray:
        return ((np.asarray(obs, dtype=np.float64) - self.center) / self.scale).astype(
            self.dtype)

    def space(self, box: spaces.Box) -> spaces.Box:
        """The image of ``box`` (bounds rounded to the dtype, as the observations)."""
        return spaces.Box(self(box.low), self(box.high), dtype=self.dtype)


class ScaleObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """One cart environment with observations ``(x - r) / L`` (and ``v dt / L``).

    Parameters
    ----------
    env : gymnasium.Env
        A cart environment (``gym.make("cartpos/...")``, wrapped or not).
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        self.scaler = _Scaler(_settings_of(env))
        self.observation_space = self.scaler.space(env.observation_space)

    def observation(self, observation):
        """The scaled observation."""
        return self.scaler(observation)


class VectorScaleObservation(VectorWrapper):
    """A cart vector environment with observations ``(x - r) / L`` (and ``v dt / L``).

    Parameters
    ----------
    env : gymnasium.vector.VectorEnv
        A native cart vector environment (``gym.make_vec("cartpos/...",
        vectorization_mode="vector_entry_point")``), wrapped or not, in any autoreset mode.

    Notes
    -----
    Unlike Gymnasium's ``VectorObservationWrapper`` (``NEXT_STEP`` and ``DISABLED`` only), it
    takes ``SAME_STEP`` too and scales ``info["final_obs"]`` (a new array; the environment's
    info is left as it was).
    """

    def __init__(self, env: VectorEnv) -> None:
        super().__init__(env)
        self.scaler = _Scaler(_settings_of(env))
        self.single_observation_space = self.scaler.space(env.single_observation_space)
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)

    def observations(self, observations):
        """The scaled observations, shape ``(num_envs, n)``."""
        return self.scaler(observations)

    def reset(self, *, seed=None, options=None):
        """Reset the environment; scaled observations."""
        obs, info = self.env.reset(seed=seed, options=options)
        return self.observations(obs), info

    def step(self, actions):
        """Step the environment; scaled observations (and ``final_obs``)."""
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        if "final_obs" in info:
            final = np.full(len(info["final_obs"]), None, dtype=object)
            for i, o in enumerate(info["final_obs"]):
                if o is not None:
                    final[i] = self.scaler(o)
            info = {**info, "final_obs": final}
        return self.observations(obs), rewards, terminated, truncated, info

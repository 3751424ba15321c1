"""The deep agents' observation map, shared by the single and the vector training envs.

Its own module so that :mod:`cartpos.deep.make_envs` (which builds the SB3 adapter lazily)
and :mod:`cartpos.deep.vecenv` (the adapter) both import it without importing each
other.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from cartpos.deep.config import DeepConfig


class ObservationScaler:
    """The affine map from the env's observation (m, m/s) to the networks' input.

    ``(x - r) / L`` and ``v dt / L`` with ``L = x_max - x_min``, from the *training* cart
    (so an agent evaluated on another cart sees the same map), or the identity. Works on one
    observation ``(n,)`` or a batch ``(N, n)``.
    """

    def __init__(self, config: DeepConfig) -> None:
        n = 1 if config.observation == "position" else 2
        span = config.x_max - config.x_min
        if config.scale_observations:
            self.center = np.array([config.target, 0.0][:n])
            self.scale = np.array([span, span / config.dt][:n])
        else:
            self.center = np.zeros(n)
            self.scale = np.ones(n)
        self.n = n

    def __call__(self, obs) -> np.ndarray:
        """Scaled ``float32`` observation(s)."""
        return ((np.asarray(obs, dtype=np.float64) - self.center) / self.scale).astype(
            np.float32)

    def space(self) -> gym.spaces.Box:
        """The networks' observation space: an unbounded ``float32`` Box of length ``n``."""
        return gym.spaces.Box(-np.inf, np.inf, (self.n,), np.float32)

"""The deep agents' view of the cart: scaled observations, single and vector training envs.

:func:`make_env` is one :class:`cartpos.envs.env.CartPositionEnv` with scaled observations that
records its episodes; :func:`make_vec_env` is ``n_envs`` carts as one native vector env
(:class:`cartpos.envs.vector_env.CartPositionVectorEnv`) behind stable-baselines3's ``VecEnv``
API (:class:`cartpos.deep.vecenv.CartposVecEnv`). Per environment both give the same
observations, rewards and episode ends, to the bit. :class:`ObservationScaler` lives in
:mod:`cartpos.deep.scaling` (re-exported here), which both modules import: ``vecenv``
no longer imports this module, so the two form no import circle.
"""

from __future__ import annotations

import gymnasium as gym

from cartpos.deep.config import DeepConfig
from cartpos.deep.scaling import ObservationScaler

__all__ = ["ObservationScaler", "make_env", "make_vec_env"]


class _ScaledObservation(gym.ObservationWrapper):
    """Apply an :class:`ObservationScaler`."""

    def __init__(self, env: gym.Env, scaler: ObservationScaler) -> None:
        super().__init__(env)
        self.scaler = scaler
        self.observation_space = scaler.space()

    def observation(self, observation):
        return self.scaler(observation)


class _EpisodeRecorder(gym.Wrapper):
    """Record the return and length of every finished episode (the learning curve)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self._ret, self._len = 0.0, 0

    def reset(self, **kwargs):
        self._ret, self._len = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._ret += float(reward)
        self._len += 1
        if terminated or truncated:
            self.returns.append(self._ret)
            self.lengths.append(self._len)
        return obs, reward, terminated, truncated, info


def make_env(config: DeepConfig) -> gym.Env:
    """One training environment of ``config``: the cart env, scaled, recording episodes.

    It truncates at ``config.horizon`` itself (no ``TimeLimit``); ``returns`` and
    ``lengths`` hold the finished episodes.
    """
    from cartpos.envs.env import CartPositionEnv

    base = CartPositionEnv(**config.env_kwargs())
    return _EpisodeRecorder(_ScaledObservation(base, ObservationScaler(config)))


def make_vec_env(config: DeepConfig):
    """``config.n_envs`` training environments as one SB3 ``VecEnv`` over the native vector env.

    Needs the ``deep`` extra; see :class:`cartpos.deep.vecenv.CartposVecEnv`.
    """
    from cartpos.deep.extra import require_deep

    require_deep()
    from cartpos.deep.vecenv import CartposVecEnv

    return CartposVecEnv(config)

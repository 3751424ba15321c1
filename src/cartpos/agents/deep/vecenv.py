"""stable-baselines3's ``VecEnv`` API over the native vector env (needs the ``deep`` extra).

:class:`CartposVecEnv` steps ``n_envs`` carts as one
:class:`cartpos.vector_env.CartPositionVectorEnv` in Gymnasium's ``SAME_STEP`` autoreset
mode, which is SB3's convention: an ended environment is reset within the step, its last
observation goes to ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``
says whether the episode was cut by the horizon rather than by leaving the track. Rewards are
``float32``, as in SB3's ``DummyVecEnv``; with ``n_envs = 1`` training on it gives the same
model, to the bit, as SB3 on :func:`cartpos.agents.deep.envs.make_env`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from cartpos.agents.deep.config import DeepConfig
from cartpos.agents.deep.envs import ObservationScaler
from cartpos.vector_env import CartPositionVectorEnv


class CartposVecEnv(VecEnv):
    """``config.n_envs`` cart environments of ``config`` for SB3, with scaled observations.

    Attributes
    ----------
    venv : CartPositionVectorEnv
        The native vector env underneath (unscaled observations).
    returns, lengths : list
        Return and length of every finished episode, in the order they finished (by
        environment index within a step): the learning curve.
    """

    def __init__(self, config: DeepConfig) -> None:
        self.venv = CartPositionVectorEnv(num_envs=config.n_envs,
                                          autoreset_mode=AutoresetMode.SAME_STEP,
                                          **config.env_kwargs())
        self.scaler = ObservationScaler(config)
        self.render_mode = None
        super().__init__(config.n_envs, self.scaler.space(), self.venv.single_action_space)
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self._ret = np.zeros(self.num_envs)
        self._len = np.zeros(self.num_envs, dtype=np.int64)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Reset every environment (with the seed SB3 set, if any); scaled observations."""
        seed = self._seeds[0]
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        self._ret[:] = 0.0
        self._len[:] = 0
        return self.scaler(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the actions for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self):
        """Step every environment; ``(observations, rewards, dones, infos)`` as SB3 wants."""
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self._ret += rewards
        self._len += 1
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": bool(truncated[i] and not terminated[i])}
            for i in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = self.scaler(info["final_obs"][i])
            self.returns.append(float(self._ret[i]))
            self.lengths.append(int(self._len[i]))
        self._ret[dones] = 0.0
        self._len[dones] = 0
        return self.scaler(obs), rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Close the native vector env."""
        self.venv.close()

    def _indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """An attribute of the (shared) environment, once per index."""
        value = getattr(self, attr_name) if attr_name == "render_mode" else getattr(
            self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set an attribute of the (shared) native vector env."""
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        """Call a method of the (shared) native vector env, once per index."""
        fn = getattr(self.venv, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """The environments are not Gymnasium-wrapped."""
        return [False for _ in self._indices(indices)]

"""stable-baselines3's ``VecEnv`` API over the native vector env (needs the ``deep`` extra).

:class:`CartposVecEnv` is built from a :class:`~cartpos.deep.config.DeepConfig`, from
an existing :class:`~cartpos.envs.vector_env.CartPositionVectorEnv` (in ``SAME_STEP`` mode), or
from the environment's keyword arguments, and steps its carts as one
:class:`cartpos.envs.vector_env.CartPositionVectorEnv` in Gymnasium's ``SAME_STEP`` autoreset
mode, which is SB3's convention: an ended environment is reset within the step, its last
observation goes to ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]``
says whether the episode was cut by the horizon rather than by leaving the track. Rewards are
``float32``, as in SB3's ``DummyVecEnv``; with ``n_envs = 1`` training on it gives the same
model, to the bit, as SB3 on :func:`cartpos.deep.make_envs.make_env`. ``infos[i]`` also
holds the single environment's ``velocity`` (m/s), ``voltage`` (V), ``time`` (s) and
``step`` of the step (for an ended episode, of its last step); ``reset_infos[i]`` the info
of the reset that autoreset made.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from cartpos.deep.config import DeepConfig
from cartpos.deep.scaling import ObservationScaler
from cartpos.envs.env import MAX_EPISODE_STEPS
from cartpos.envs.vector_env import INFO_KEYS, CartPositionVectorEnv
from cartpos.errors import ConfigError


class _EnvScaler:
    """:mod:`cartpos.envs.wrappers`' observation scaling (or the identity) for the adapter."""

    def __init__(self, venv: CartPositionVectorEnv, scale: bool) -> None:
        from cartpos.envs.wrappers import _Scaler

        self.inner = _Scaler(venv.settings) if scale else None
        self.box = venv.single_observation_space
        self.n = venv.settings.n_obs

    def __call__(self, obs) -> np.ndarray:
        return np.asarray(obs) if self.inner is None else self.inner(obs)

    def space(self):
        return self.box if self.inner is None else self.inner.space(self.box)


class CartposVecEnv(VecEnv):
    """Cart environments for SB3: from a config, a vector env or the env's arguments.

    Parameters
    ----------
    source : DeepConfig or CartPositionVectorEnv or None
        A :class:`DeepConfig` (its ``n_envs`` carts, its observation scaling, its horizon);
        a native vector env in ``SAME_STEP`` autoreset mode (used as it is); or ``None``:
        build ``CartPositionVectorEnv(num_envs, autoreset_mode=SAME_STEP, **env_kwargs)``
        with the spec's 50-step limit unless ``max_episode_steps`` is given.
    num_envs : int
        Number of environments when ``source`` is ``None`` (default 1).
    scale_observations : bool
        With a vector env or keyword arguments: feed SB3 :mod:`cartpos.envs.wrappers`' scaled
        observations (``(x - r) / L``, ``v dt / L``, in the env's dtype) instead of raw ones
        (default False). A config brings its own ``scale_observations``.
    **env_kwargs
        The environment's keyword arguments (``source`` ``None`` only).

    Attributes
    ----------
    venv : CartPositionVectorEnv
        The native vector env underneath (unscaled observations).
    returns, lengths : list
        Return and length of every finished episode, in the order they finished (by
        environment index within a step): the learning curve.

    Raises
    ------
    ConfigError
        For a vector env not in ``SAME_STEP`` mode, keyword arguments beside a config or a
        vector env, or a bad environment argument.

    Examples
    --------
    >>> from cartpos.deep.vecenv import CartposVecEnv
    >>> env = CartposVecEnv(num_envs=4, reward="sparse", observation="position-velocity",
    ...                     dtype="float32", scale_observations=True)
    >>> env.reset().shape, env.observation_space.dtype.name
    ((4, 2), 'float32')
    """

    def __init__(self, source: DeepConfig | CartPositionVectorEnv | None = None, *,
                 num_envs: int = 1, scale_observations: bool = False,
                 **env_kwargs: Any) -> None:
        if isinstance(source, DeepConfig):
            if env_kwargs:
                raise ConfigError(f"CartposVecEnv takes a DeepConfig or environment "
                                  f"arguments, not both; got {sorted(env_kwargs)}")
            venv = CartPositionVectorEnv(num_envs=source.n_envs,
                                         autoreset_mode=AutoresetMode.SAME_STEP,
                                         **source.env_kwargs())
            scaler: Any = ObservationScaler(source)
        elif isinstance(source, CartPositionVectorEnv):
            if env_kwargs:
                raise ConfigError(f"CartposVecEnv takes a vector env or environment "
                                  f"arguments, not both; got {sorted(env_kwargs)}")
            if source.autoreset_mode is not AutoresetMode.SAME_STEP:
                raise ConfigError(f"CartposVecEnv needs a vector env in SAME_STEP autoreset "
                                  f"mode (SB3's convention), got {source.autoreset_mode}")
            venv = source
            scaler = _EnvScaler(venv, scale_observations)
        elif source is None:
            env_kwargs.setdefault("max_episode_steps", MAX_EPISODE_STEPS)
            venv = CartPositionVectorEnv(num_envs=num_envs,
                                         autoreset_mode=AutoresetMode.SAME_STEP,
                                         **env_kwargs)
            scaler = _EnvScaler(venv, scale_observations)
        else:
            raise ConfigError(f"CartposVecEnv takes a DeepConfig, a CartPositionVectorEnv or "
                              f"None, got {source!r}")
        self.venv = venv
        self.scaler = scaler
        self.render_mode = None
        super().__init__(venv.num_envs, self.scaler.space(), self.venv.single_action_space)
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self._ret = np.zeros(self.num_envs)
        self._len = np.zeros(self.num_envs, dtype=np.int64)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Reset every environment (with the seed SB3 set, if any); scaled observations."""
        seed = self._seeds[0]
        obs, info = self.venv.reset(seed=seed)
        self.reset_infos = [{k: info[k][i].item() for k in INFO_KEYS}
                            for i in range(self.num_envs)]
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
            {**{k: info[k][i].item() for k in INFO_KEYS},
             "TimeLimit.truncated": bool(truncated[i] and not terminated[i])}
            for i in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            final = info["final_info"]
            infos[i].update({k: final[k][i].item() for k in INFO_KEYS})
            self.reset_infos[i] = {k: info[k][i].item() for k in INFO_KEYS}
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

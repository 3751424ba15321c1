"""The native vector environment: ``num_envs`` carts stepped together over NumPy arrays.

``gymnasium.make_vec("cartpos/CartPosition-v0", num_envs=N,
vectorization_mode="vector_entry_point", **kwargs)`` builds a :class:`CartPositionVectorEnv`:
a :class:`gymnasium.vector.VectorEnv` that takes the keyword arguments of the single
environment (:class:`cartpos.envs.env.CartPositionEnv`, validated by the same
:class:`cartpos.envs.env.EnvSettings`) and, per sub-environment, produces the single
environment's trajectory to the bit under the same actions.

Why the bits agree
------------------
The step is :func:`cartpos.core.dynamics.transition` itself (the one transition of every
engine, off-track test included), called on arrays: its scalar formulas
are elementwise NumPy operations in the same order, and NumPy, like Python, rounds each
IEEE-754 operation once (no fused multiply-add). Rewards go through
:func:`cartpos.envs.vector_rewards.array_reward` (array twins of the built-in rewards, or a loop
over :func:`cartpos.rewards.transition_reward`). Actions map to voltages as in the single
environment: ``voltages[i]``, or ``clip(a, -1, 1) * vmax`` in float64.

Autoreset
---------
``autoreset_mode`` is Gymnasium's: ``NEXT_STEP`` (default, as ``SyncVectorEnv``): the step
after a sub-environment ended resets it, ignores its action and returns its start
observation with reward 0, ``terminated = truncated = False`` and the reset's info.
``SAME_STEP``: an ended sub-environment is reset within the step; its last observation and
info are in ``info["final_obs"]`` / ``info["final_info"]``. ``DISABLED``: the caller resets
ended sub-environments with ``reset(options={"reset_mask": mask})``. The info dicts have
``SyncVectorEnv``'s layout (a ``_key`` mask beside every ``key``).

Start states and seeds
----------------------
Each sub-environment has its own generator, as each environment of a ``SyncVectorEnv``:
``reset(seed=s)`` seeds sub-environment ``i`` with ``s + i``, ``reset(seed=[s_0, ...])``
with ``s_i`` (``None`` entries keep their generator), exactly as ``SyncVectorEnv`` seeds its
environments. A start range (``x0_range`` / ``v0_range``, as arguments or reset options) is
drawn per sub-environment from its generator, position first, so the starts are independent
across sub-environments and sub-environment ``i`` draws what a single environment seeded
``s_i`` draws, autoresets included. The generators are NumPy's PCG64 streams held as one
array (:mod:`cartpos.envs.vector_streams`): a reset or an autoreset draws the starts of all the
sub-environments it restarts in one compiled pass, to the bits of the per-environment
generators.

Time limit
----------
``max_episode_steps`` (the spec's 50 when built by ``make_vec``) truncates as ``TimeLimit``
does on the single environment; ``horizon`` as the single environment's own ``horizon``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from cartpos.core.dynamics import DEFAULT_INTEGRATOR, transition
from cartpos.core.validate import as_int
from cartpos.envs.env import RENDER_MODES, EnvSettings, Start, render_ansi, render_rgb
from cartpos.envs.task_spec import TaskSpec, task_spec
from cartpos.envs.vector_streams import Streams
from cartpos.errors import ConfigError
from cartpos.infra.resources import check_memory

ENV_BYTES = 400
"""Bytes one sub-environment costs while it steps: its state, counters, flags, generator
slots, and a step's observation, reward, info and autoreset arrays (about 40 float64s)."""

INFO_KEYS = ("velocity", "voltage", "time", "step")
"""Keys of the per-step info, as in the single environment."""


def _autoreset_mode(mode) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        return mode
    try:
        return AutoresetMode(mode)
    except ValueError:
        allowed = ", ".join(repr(m.value) for m in AutoresetMode)
        raise ConfigError(f"unknown autoreset_mode {mode!r}; allowed: {allowed}") from None


class CartPositionVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`cartpos.envs.env.CartPositionEnv`, stepped as arrays.

    Parameters
    ----------
    num_envs : int
        Number of sub-environments (>= 1).
    reward, integrator, **kwargs
        The single environment's arguments (see :class:`cartpos.envs.env.EnvSettings`).
    max_episode_steps : int or None
        Time limit in steps (``TimeLimit`` semantics); ``make_vec`` passes the spec's 50.
        ``None`` (direct construction): no limit but ``horizon``.
    autoreset_mode : AutoresetMode or str
        ``NEXT_STEP`` (default), ``SAME_STEP`` or ``DISABLED``.

    Notes
    -----
    ``reset(seed=s)`` seeds :attr:`np_random` with ``s`` and sub-environment ``i``'s generator
    with ``s + i``; ``reset(seed=[s_0, ..., s_n-1])`` seeds sub-environment ``i`` with ``s_i``
    (and :attr:`np_random` with ``s_0``), as ``SyncVectorEnv`` does. The generators only draw
    start states (the dynamics are deterministic). ``reset(options=...)`` takes the single
    environment's ``x0`` and ``v0`` (numbers, or arrays of shape ``(num_envs,)``),
    ``x0_range`` and ``v0_range`` (drawn per sub-environment), and Gymnasium's
    ``reset_mask`` (a bool array of shape ``(num_envs,)``: reset only those).

    Examples
    --------
    >>> import gymnasium as gym, numpy as np, cartpos
    >>> envs = gym.make_vec("cartpos/CartPosition-v0", num_envs=3,
    ...                     vectorization_mode="vector_entry_point", integrator="paper-code")
    >>> obs, info = envs.reset(seed=0)
    >>> obs, rewards, terminated, truncated, info = envs.step(np.array([10, 5, 0]))
    >>> obs[:, 0].tolist(), rewards.tolist()
    ([10.0, 0.0, -10.0], [5.0, 0.0, 0.0])
    """

    metadata: ClassVar[dict] = {"render_modes": list(RENDER_MODES), "render_fps": 5,
                                "autoreset_mode": AutoresetMode.NEXT_STEP}

    _spec: TaskSpec | None = None

    @property
    def spec(self) -> TaskSpec | None:  # type: ignore[override]
        """The spec ``make_vec`` gave, its ``reward_threshold`` this task's.

        (:mod:`cartpos.envs.task_spec`: over the time limit ``max_episode_steps`` or ``horizon``.)
        """
        return self._spec

    @spec.setter
    def spec(self, value) -> None:
        s = self.settings
        limits = [h for h in (s.horizon, self.max_episode_steps) if h is not None]
        self._spec = task_spec(value, s.threshold_task(), min(limits) if limits else None,
                               False)

    def __init__(
        self,
        num_envs: int = 1,
        reward: str = "sparse",
        integrator: str = DEFAULT_INTEGRATOR,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        s = EnvSettings.from_kwargs(reward=reward, integrator=integrator, **kwargs)
        self.settings = s
        self.params = s.params
        self.num_envs = as_int("num_envs", num_envs, 1)
        check_memory(ENV_BYTES * self.num_envs, f"a vector environment of {self.num_envs:,} "
                     "carts", "use a smaller num_envs")
        if max_episode_steps is not None:
            max_episode_steps = as_int("max_episode_steps", max_episode_steps, 1)
        self.max_episode_steps = max_episode_steps
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.render_mode = s.render_mode
        self.metadata = {**type(self).metadata, "render_fps": s.render_fps,
                         "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = s.observation_space()
        self.single_action_space = s.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._volts = np.array(s.voltages, dtype=np.float64)
        n = self.num_envs
        self._x = np.full(n, self.params.x0)
        self._v = np.full(n, self.params.v0)
        self._k = np.zeros(n, dtype=np.int64)
        self._ended = np.zeros(n, dtype=bool)
        self._everyone = np.ones(n, dtype=bool)
        self._dtype = s.obs_dtype
        self._default_start = s.start(None)
        s.array_score  # noqa: B018 - builds (compiles, or loads) the reward now, not in step
        self._streams = Streams(n)
        if self._default_start.random:
            self._streams.warm()  # load the draw kernels now, not at the first autoreset
        s.warn_hidden_velocity()

    # ------------------------------------------------------------------ helpers
    def _obs(self) -> np.ndarray:
        if self.settings.observation == "position":
            return self._x[:, None].astype(self._dtype)
        return np.stack([self._x, self._v], axis=1).astype(self._dtype, copy=False)

    def sub_rng(self, i: int) -> np.random.Generator:
        """A generator at sub-environment ``i``'s stream position (a copy; see the notes).

        What it draws is what the sub-environment's next start draws would be, as the
        ``np_random`` of a single environment seeded alike (unseeded: from fresh entropy).
        Drawing from it does not advance the sub-environment's stream.
        """
        return self._streams.generator(as_int("i", i, 0))

    def _seed(self, seed, mask: np.ndarray) -> None:
        """Seed :attr:`np_random` and the generators of ``mask`` (see the class notes)."""
        n = self.num_envs
        if seed is None:
            return
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != n or not all(
                    s is None or (not isinstance(s, bool) and isinstance(s, (int, np.integer))
                                  and s >= 0) for s in seeds):
                raise ConfigError(f"seed must be an integer, None or a list of {n} "
                                  f"non-negative integers (or None), got {seed!r}")
            first = seeds[0]
            super().reset(seed=None if first is None else int(first))
        elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"seed must be an integer or None (or a list of {n}), got "
                              f"{seed!r}")
        else:
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(n)]
        for i in np.flatnonzero(mask).tolist():
            if seeds[i] is not None:
                self._streams.seed(i, int(seeds[i]))

    def _place(self, mask: np.ndarray, start: Start) -> None:
        """Restart the sub-environments of ``mask`` at ``start``.

        A range is drawn for all of them in one pass over their streams
        (:meth:`cartpos.envs.vector_streams.Streams.uniform`), the position first, as
        :meth:`cartpos.envs.env.Start.draw` draws for one environment.
        """
        if not start.random:
            self._restart(mask, start.x[0], start.v[0])
            return
        index = np.flatnonzero(mask)
        ranges = [r for r in (start.x[1], start.v[1]) if r is not None]
        draws = self._streams.uniform(index, ranges)
        col = 0
        for target, (value, bounds) in ((self._x, start.x), (self._v, start.v)):
            if bounds is not None:
                target[index] = draws[:, col]
                col += 1
            else:
                target[index] = value if np.ndim(value) == 0 else value[index]
        self._k[mask] = 0
        self._ended[mask] = False

    def _info(self, V: np.ndarray, mask: np.ndarray | None = None) -> dict:
        """Info of every sub-environment (``mask``: only these; the others zero, masked)."""
        values = {"velocity": self._v.copy(), "voltage": V,
                  "time": self._k * self.params.dt, "step": self._k.copy()}
        info: dict[str, Any] = {}
        for key in INFO_KEYS:
            if mask is None:
                info[key], info[f"_{key}"] = values[key], self._everyone.copy()
            else:
                info[key] = np.where(mask, values[key], 0).astype(values[key].dtype)
                info[f"_{key}"] = mask.copy()
        return info

    def voltages_of(self, actions) -> np.ndarray:
        """Voltages (V), shape ``(num_envs,)``, of a batch of actions (continuous: clipped).

        Raises
        ------
        ConfigError
            If the batch has the wrong shape, a discrete action is not an integer in
            ``[0, len(voltages))``, or a continuous one is not finite.
        """
        n = self.num_envs
        a = np.asarray(actions)
        if self.settings.action_type == "discrete":
            if a.shape != (n,) or a.dtype.kind not in "iu":
                raise ConfigError(f"actions must be {n} integers (shape ({n},)), got "
                                  f"{actions!r}")
            if a.min() < 0 or a.max() >= self._volts.size:
                raise ConfigError(f"actions {actions!r} are not all in "
                                  f"[0, {self._volts.size})")
            return self._volts[a]
        if a.size != n or a.dtype.kind not in "iuf" or a.shape not in ((n,), (n, 1)):
            raise ConfigError(f"actions must be {n} numbers (shape ({n}, 1)), got {actions!r}")
        a = a.astype(np.float64).reshape(n)
        if not np.isfinite(a).all():
            raise ConfigError(f"actions {actions!r} must be finite (clipped to [-1, 1])")
        return np.clip(a, -1.0, 1.0) * self.settings.vmax

    def _restart(self, mask: np.ndarray, x0, v0) -> None:
        """Put the sub-environments of ``mask`` at ``(x0, v0)`` (numbers or full arrays)."""
        self._x[mask] = x0 if np.ndim(x0) == 0 else x0[mask]
        self._v[mask] = v0 if np.ndim(v0) == 0 else v0[mask]
        self._k[mask] = 0
        self._ended[mask] = False

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Reset every sub-environment (or those of ``options["reset_mask"]``).

        Parameters
        ----------
        seed : int, list of int or None
            ``s`` seeds sub-environment ``i`` with ``s + i``; a list of ``num_envs`` seeds
            (or ``None`` entries) seeds each sub-environment reset with its own.
        options : dict or None
            ``x0``, ``v0`` (numbers or arrays of shape ``(num_envs,)``), ``x0_range``,
            ``v0_range`` (``(low, high)``), ``reset_mask``.

        Returns
        -------
        observations, info
            Observations of all sub-environments, and the info of those reset (masked).
        """
        if options is not None and not isinstance(options, dict):
            raise ConfigError(f"reset options must be a dict, got {options!r}")
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ConfigError(f"reset_mask must be a bool array of shape "
                                  f"({self.num_envs},) with a True entry, got {mask!r}")
        start = self.settings.start(opts if opts else None)
        for name, (value, _) in (("x0", start.x), ("v0", start.v)):
            if np.ndim(value) and np.shape(value) != (self.num_envs,):
                raise ConfigError(f"reset option {name} must be a number or an array of "
                                  f"shape ({self.num_envs},), got shape {np.shape(value)}")
        self._seed(seed, mask)
        self._place(mask, start)
        return self._obs(), self._info(np.zeros(self.num_envs), mask)

    def step(self, actions):
        """Step every sub-environment; returns the batched Gymnasium 5-tuple."""
        V = self.voltages_of(actions)
        mode = self.autoreset_mode
        s, p = self.settings, self.params
        restart = None  # the sub-environments that NEXT_STEP autoreset restarts now
        if mode is AutoresetMode.NEXT_STEP and self._ended.any():
            restart = self._ended.copy()
        if mode is AutoresetMode.DISABLED and self._ended.any():
            raise ConfigError(
                f"sub-environment(s) {np.flatnonzero(self._ended).tolist()} ended; reset them "
                "with reset(options={'reset_mask': ...}) first (autoreset_mode DISABLED)")
        xb, vb = self._x, self._v
        x, v, out = transition(s.track, xb, vb, V)
        if restart is not None:
            live = ~restart
            rewards = np.zeros(self.num_envs)
            rewards[live] = s.array_score(xb[live], vb[live], V[live], x[live], v[live],
                                        p.target, p.dt)
            V = np.where(restart, 0.0, V)
        else:
            rewards = s.array_score(xb, vb, V, x, v, p.target, p.dt)
        bad = ~(np.isfinite(x) & np.isfinite(v) & np.isfinite(rewards))
        if restart is not None:
            bad &= ~restart
        if bad.any():  # the first one raises the single env's error; nothing moves
            i = int(np.flatnonzero(bad)[0])
            s.check_transition(float(xb[i]), float(vb[i]), float(V[i]), float(x[i]),
                               float(v[i]), float(rewards[i]), f"sub-environment {i}",
                               int(self._k[i]) + 1)
        self._x, self._v = x, v
        self._k = self._k + 1
        if restart is not None:
            self._place(restart, self._default_start)
        # a restarted sub-environment stands at its start, which lies on the track
        terminated = out if restart is None else out & ~restart
        truncated = np.zeros(self.num_envs, dtype=bool)
        if s.horizon is not None:
            truncated |= (self._k >= s.horizon) & ~terminated
        if self.max_episode_steps is not None:
            truncated |= self._k >= self.max_episode_steps
        self._ended = terminated | truncated
        info = self._info(V)
        if mode is AutoresetMode.SAME_STEP and self._ended.any():
            done = self._ended.copy()
            final_obs = np.full(self.num_envs, None, dtype=object)
            obs = self._obs()
            for i in np.flatnonzero(done):
                final_obs[i] = obs[i]
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"] = self._info(V, done)
            info["_final_info"] = done.copy()
            self._place(done, self._default_start)
            start = self._info(np.zeros(self.num_envs), done)
            for key in INFO_KEYS:
                info[key] = np.where(done, start[key], info[key])
        return self._obs(), rewards, terminated, truncated, info

    def render(self) -> tuple | None:
        """One frame (``rgb_array``) or text line (``ansi``) per sub-environment."""
        if self.render_mode == "ansi":
            return tuple(render_ansi(self.params, float(x), float(v), int(k))
                         for x, v, k in zip(self._x, self._v, self._k, strict=True))
        if self.render_mode == "rgb_array":
            return tuple(render_rgb(self.params, float(x)) for x in self._x)
        return None

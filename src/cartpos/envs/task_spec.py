"""The environments' ``spec.reward_threshold``: 90% of the proven optimum of their own task.

A made environment's spec (``env.spec``, set by ``gymnasium.make`` / ``make_vec``) is a
:class:`TaskSpec`: a Gymnasium :class:`~gymnasium.envs.registration.EnvSpec` whose
``reward_threshold`` follows the keyword arguments the environment was made with. It is
:func:`reward_threshold` of the task (cart, start, reward, shaping, integrator, voltages) and
the horizon (the spec's ``max_episode_steps``, or the environment's own ``horizon``, the
shorter), computed on first read and memoised per task, so ``make`` itself pays nothing.
Where no optimum is proven (random starts, continuous actions, no horizon, a reward the
optimizer cannot prove optimal) it is ``None``.
"""

from __future__ import annotations

import functools
from dataclasses import fields
from typing import Any

from gymnasium.envs.registration import EnvSpec

from cartpos.errors import CartposError

SHARE = 0.9
"""The share of the optimum the threshold asks for (within 10% of it)."""

_OPTIMIZER: list = []
"""The optimizer :func:`reward_threshold` asks (:func:`set_optimizer`)."""


def set_optimizer(fn) -> None:
    """Use ``fn`` (the signature of :func:`cartpos.control.optimal.best_total_reward`).

    ``import cartpos`` sets it: the optimizer lives in ``control/``, a layer after ``envs/``,
    so this layer is handed it rather than importing it.
    """
    _OPTIMIZER[:] = [fn]


@functools.lru_cache(maxsize=256)
def reward_threshold(task: tuple, steps: int) -> float | None:
    """``optimum - (1 - SHARE) |optimum|`` of ``task`` over ``steps`` steps, or None.

    Parameters
    ----------
    task : tuple
        ``(params, integrator, reward, potential, gamma, voltages)``, as
        :meth:`cartpos.envs.env.EnvSettings.threshold_task` gives it.
    steps : int
        The horizon (steps).

    Returns
    -------
    float or None
        90% of a positive optimum, or 10% below a negative one (so the threshold is always
        attainable), of the best total reward proven by
        :func:`cartpos.control.optimal.best_total_reward` (with a potential: of the shaped
        reward); ``None`` when the optimum is not proven, the optimizer refuses the task, or
        no optimizer was set.
    """
    from cartpos.envs.vector_rewards import env_reward

    if not _OPTIMIZER:
        return None
    best_total_reward = _OPTIMIZER[0]
    params, integrator, reward, potential, gamma, voltages = task
    score = reward if potential is None else \
        env_reward(reward, potential, gamma, params.x_min, params.x_max)
    try:
        best = best_total_reward(params, integrator, score, voltages=voltages, steps=steps)
    except CartposError:
        return None
    if not best.proven or best.value is None:
        return None
    value = float(best.value)
    return value - (1.0 - SHARE) * abs(value)


class TaskSpec(EnvSpec):
    """An :class:`EnvSpec` whose ``reward_threshold`` is its task's (see the module notes).

    Built by :func:`task_spec`; assigning ``reward_threshold`` fixes it to that value. The
    task is plain data, so the spec deep-copies and pickles like any other.
    """

    @property
    def reward_threshold(self) -> float | None:  # type: ignore[override]
        """:func:`reward_threshold` of the task and the horizon (None if no optimum applies)."""
        found = self.__dict__.get("_task")
        if found is None:
            return self.__dict__.get("_reward_threshold")
        task, own_horizon, spec_limit = found
        steps = [h for h in (own_horizon, self.max_episode_steps if spec_limit else None)
                 if h is not None]
        if task is None or not steps:
            return None
        return reward_threshold(task, min(steps))

    @reward_threshold.setter
    def reward_threshold(self, value: float | None) -> None:
        self.__dict__["_reward_threshold"] = value
        self.__dict__["_task"] = None


def task_spec(spec: EnvSpec | None, task: tuple | None, horizon: int | None,
              spec_limit: bool) -> TaskSpec | None:
    """``spec`` as a :class:`TaskSpec` of ``task``.

    Parameters
    ----------
    spec : EnvSpec or None
        The spec ``make`` assigns (None stays None).
    task : tuple or None
        :meth:`cartpos.envs.env.EnvSettings.threshold_task` (None: no optimum applies).
    horizon : int or None
        The environment's own time limit, in steps.
    spec_limit : bool
        Whether the spec's ``max_episode_steps`` limits the episodes too (the single
        environment's ``TimeLimit``; the vector environment passes its limit as ``horizon``).
    """
    if spec is None:
        return None
    kwargs: dict[str, Any] = {f.name: getattr(spec, f.name) for f in fields(EnvSpec)
                              if f.init and f.name != "reward_threshold"}
    out = TaskSpec(**kwargs)
    out.__dict__["_task"] = (task, horizon, spec_limit)
    return out

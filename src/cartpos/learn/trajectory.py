"""One trajectory of the cart: :class:`Rollout`, and :func:`rollout` that rolls a policy on it.

A policy (learned or classical) rolled on the cart gives a :class:`Rollout`; so does the
greedy validation run of a training.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cartpos.core.dynamics import (
    DEFAULT_INTEGRATOR,
    CartParams,
    check_stable,
    track_of,
    transition,
)
from cartpos.errors import ParameterError, RewardError
from cartpos.learn.finite_checks import REWARD, STATE, rollout_where, transition_error
from cartpos.rewards import TransitionFn, canonical_reward, transition_reward

__all__ = ["Policy", "Rollout", "rollout"]


@dataclass
class Rollout:
    """One trajectory of the cart.

    Attributes
    ----------
    positions, velocities : numpy.ndarray
        ``n + 1`` values (m, m/s), starting at ``x(0), v(0)``.
    voltages, rewards : numpy.ndarray
        ``n`` values: the voltage applied at each step (V) and the reward it earned.
    terminated : bool
        Whether the cart left the bounds (the last position is outside).
    dt : float
        Step size, in s.
    """

    positions: np.ndarray
    velocities: np.ndarray
    voltages: np.ndarray
    rewards: np.ndarray
    terminated: bool
    dt: float

    def to_dict(self) -> dict:
        """Return the rollout as JSON-ready lists."""
        return {
            "positions": self.positions.tolist(),
            "velocities": self.velocities.tolist(),
            "voltages": self.voltages.tolist(),
            "rewards": self.rewards.tolist(),
            "terminated": bool(self.terminated),
            "dt": self.dt,
        }


Policy = Callable[[float, float, int], float]
"""A policy maps ``(x, v, k)`` (m, m/s, step index) to a voltage in V."""


def rollout(
    policy: Policy,
    params: CartParams,
    integrator: str = DEFAULT_INTEGRATOR,
    steps: int = 50,
    *,
    reward: TransitionFn | str | None = None,
    stop_out_of_bounds: bool = True,
    label: str = "the rollout",
) -> Rollout:
    """Run ``policy`` on the cart from ``(x0, v0)`` for up to ``steps`` steps.

    Parameters
    ----------
    policy : callable
        ``policy(x, v, k) -> V``.
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS` (default
        :data:`~cartpos.core.dynamics.DEFAULT_INTEGRATOR`, ``euler``).
    steps : int
        Horizon, in steps.
    reward : callable or str, optional
        A reward spec, or a reward of the whole transition
        ``R(x, v, V, x_next, v_next, r, dt)`` (see :func:`cartpos.rewards.transition_reward`);
        zeros if omitted.
    stop_out_of_bounds : bool
        End the rollout at the first position outside ``[x_min, x_max]`` (as training does).
    label : str
        What the rollout is, for error messages.

    Returns
    -------
    Rollout

    Raises
    ------
    NonFiniteError
        At the first step whose state or reward is not finite (see
        :mod:`cartpos.learn.finite_checks`).
    RewardError
        If a user reward raises or returns a non-number.
    """
    if int(steps) != steps or steps < 1:
        raise ParameterError(f"steps must be a positive integer, got {steps!r}")
    check_stable(integrator, params)
    trk = track_of(params, integrator)
    rfn = transition_reward(reward) if isinstance(reward, str) else reward
    name = canonical_reward(reward) if isinstance(reward, str) else \
        getattr(reward, "__qualname__", repr(reward))
    x, v = params.x0, params.v0
    xs, vs, us, rs = [x], [v], [], []
    terminated = False
    for k in range(int(steps)):
        V = float(policy(x, v, k))
        x0, v0 = x, v
        x, v, out = transition(trk, x, v, V)
        if not (math.isfinite(x) and math.isfinite(v)):
            raise transition_error(STATE, rollout_where(label, k + 1), 0.0, x0, v0, V, x, v)
        rt = 0.0
        if rfn is not None:
            try:
                rt = float(rfn(x0, v0, V, x, v, params.target, params.dt))
            except RewardError as exc:
                raise RewardError(f"{exc} ({rollout_where(label, k + 1)})") from None
            if not math.isfinite(rt):
                raise transition_error(REWARD, rollout_where(label, k + 1), rt, x0, v0, V, x,
                                       v, reward=name)
        xs.append(x)
        vs.append(v)
        us.append(V)
        rs.append(rt)
        if out:
            terminated = True
            if stop_out_of_bounds:
                break
    return Rollout(np.array(xs), np.array(vs), np.array(us), np.array(rs), terminated, params.dt)

"""Rolling a policy (learned or classical) on the cart."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from cartpos.agents.qlearning import Rollout
from cartpos.dynamics import CartParams, advance, check_stable, integrator_code
from cartpos.errors import ParameterError
from cartpos.rewards import TransitionFn, transition_reward

Policy = Callable[[float, float, int], float]
"""A policy maps ``(x, v, k)`` (m, m/s, step index) to a voltage in V."""


def rollout(
    policy: Policy,
    params: CartParams,
    integrator: str = "euler",
    steps: int = 50,
    *,
    reward: TransitionFn | str | None = None,
    stop_out_of_bounds: bool = True,
) -> Rollout:
    """Run ``policy`` on the cart from ``(x0, v0)`` for up to ``steps`` steps.

    Parameters
    ----------
    policy : callable
        ``policy(x, v, k) -> V``.
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.dynamics.INTEGRATORS`.
    steps : int
        Horizon, in steps.
    reward : callable or str, optional
        A reward name, or a reward of the whole transition
        ``R(x, v, V, x_next, v_next, r, dt)`` (see :func:`cartpos.rewards.transition_reward`);
        zeros if omitted.
    stop_out_of_bounds : bool
        End the rollout at the first position outside ``[x_min, x_max]`` (as training does).

    Returns
    -------
    Rollout
    """
    if int(steps) != steps or steps < 1:
        raise ParameterError(f"steps must be a positive integer, got {steps!r}")
    check_stable(integrator, params)
    code = integrator_code(integrator)
    rfn = transition_reward(reward) if isinstance(reward, str) else reward
    zoh = params.zoh
    x, v = params.x0, params.v0
    xs, vs, us, rs = [x], [v], [], []
    terminated = False
    for k in range(int(steps)):
        V = float(policy(x, v, k))
        x0, v0 = x, v
        x, v = advance(code, x, v, V, params.dt, params.alpha, params.beta, *zoh)
        xs.append(x)
        vs.append(v)
        us.append(V)
        rs.append(float(rfn(x0, v0, V, x, v, params.target, params.dt))
                  if rfn is not None else 0.0)
        if x < params.x_min or x > params.x_max:
            terminated = True
            if stop_out_of_bounds:
                break
    return Rollout(np.array(xs), np.array(vs), np.array(us), np.array(rs), terminated, params.dt)

"""Exact branch-and-bound over voltage sequences for the best total reward.

R1 ``-(x - r)^2`` is not linear, so its optimum is found by a depth-first search over the
voltage of each step (in time order), compiled with numba. A branch is cut when the cost
already paid plus a *valid lower bound* on the cost still to come is no better than the best
complete sequence found so far.

The bound: from the state ``(x, v)`` after step ``k`` the position ``m`` steps later is
``x + a_m v + sum_i g_{m,i} V_i``; letting each future step choose its own voltages in
``[min V, max V]`` independently gives an interval for it, and the squared distance of
``r`` from that interval can only under-estimate that step's cost. Leaving the track ends
the episode (its step's cost is paid, later steps cost nothing), so a future step that can
be outside the bounds is bounded by 0. The search is exact in floating point: every leaf is
scored by the same arithmetic as :func:`cartpos.dynamics.advance`, and the returned sequence
is re-simulated and re-scored by the caller.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cartpos.errors import UnknownNameError
from cartpos.lqr import discrete_model


def horizon_tables(A: np.ndarray, B: np.ndarray, steps: int, vlo: float, vhi: float):
    """Tables ``(a, lo, hi)``: ``x_{k+m} - x_k - a[m] v_k`` lies in ``[lo[m], hi[m]]``."""
    a = np.zeros(steps + 1)
    lo = np.zeros(steps + 1)
    hi = np.zeros(steps + 1)
    Am = np.eye(2)
    imp = []
    for m in range(1, steps + 1):
        imp.append((np.linalg.matrix_power(A, m - 1) @ B)[0])
        Am = A @ Am
        a[m] = Am[0, 1]
        g = np.array(imp)
        lo[m] = np.minimum(g * vlo, g * vhi).sum()
        hi[m] = np.maximum(g * vlo, g * vhi).sum()
    return a, lo, hi


SLACK = 1e-9
"""Widening (m) of every predicted interval, covering rounding of the linear prediction."""


@njit(cache=True)
def _cost(rcode, x, r):
    # minus the reward of rewards.reward_value, with the very same comparisons
    if rcode == 0:
        d = x - r
        return d * d
    if rcode == 1:
        if r / 2.0 < x < 3.0 * r / 2.0:
            return -(r / 2.0 - abs(x - r))
        return 0.0
    if r - 0.1 < x < r + 0.1:
        return -5.0
    if (r - 1.0 <= x <= r - 0.1) or (r + 0.1 <= x <= r + 1.0):
        return -1.0
    return 0.0


@njit(cache=True)
def _tail_bound(rcode, x, v, left, r, a, lo, hi, x_min, x_max):
    # lower bound on the cost of steps k+1..k+left given (x, v) at step k
    total = 0.0
    for m in range(1, left + 1):
        base = x + a[m] * v
        xl = base + lo[m] - SLACK
        xh = base + hi[m] + SLACK
        if r < xl:
            dist = xl - r
        elif r > xh:
            dist = r - xh
        else:
            dist = 0.0
        if rcode == 0:
            if xl < x_min or xh > x_max:
                # the cart may have left: this step and the rest may cost nothing
                break
            total += dist * dist
        elif rcode == 1:
            if r > 0.0 and dist < r / 2.0:
                total -= r / 2.0 - dist
        else:
            if dist < 0.1:
                total -= 5.0
            elif dist <= 1.0:
                total -= 1.0
    return total


@njit(cache=True)
def _dfs(rcode, code, x0, v0, steps, volts, dt, alpha, beta, xv, xV, vv, vV, r, x_min, x_max,
         a, lo, hi, best_cost, best_seq, node_limit):
    n_a = volts.size
    xs = np.zeros(steps + 1)
    vs = np.zeros(steps + 1)
    cost = np.zeros(steps + 1)
    seq = np.zeros(steps, dtype=np.int64)
    order = np.zeros((steps, n_a), dtype=np.int64)
    pos = np.zeros(steps, dtype=np.int64)
    cx = np.zeros((steps, n_a))
    cv = np.zeros((steps, n_a))
    cb = np.zeros((steps, n_a))
    xs[0], vs[0] = x0, v0
    nodes = 0
    depth = 0
    pos[0] = -1
    # expand root
    need_expand = True
    while depth >= 0:
        if need_expand:
            # evaluate the children of the node at `depth`
            x, v = xs[depth], vs[depth]
            left = steps - depth - 1
            for i in range(n_a):
                V = volts[i]
                if code == 0:
                    x1 = x + dt * v
                    v1 = v + dt * (alpha * v + beta * V)
                elif code == 1:
                    v1 = v + dt * (alpha * v + beta * V)
                    x1 = x + dt * v1
                elif code == 2:
                    x1 = x + xv * v + xV * V
                    v1 = vv * v + vV * V
                else:
                    v1 = v + (alpha * v + beta * V)
                    x1 = x + dt * v1
                c1 = cost[depth] + _cost(rcode, x1, r)
                cx[depth, i] = x1
                cv[depth, i] = v1
                if x1 < x_min or x1 > x_max or left == 0:
                    cb[depth, i] = c1  # leaf: the episode ends here
                else:
                    cb[depth, i] = c1 + _tail_bound(rcode, x1, v1, left, r, a, lo, hi, x_min, x_max)
            # order children by bound (insertion sort)
            for i in range(n_a):
                order[depth, i] = i
            for i in range(1, n_a):
                j = i
                while j > 0 and cb[depth, order[depth, j]] < cb[depth, order[depth, j - 1]]:
                    t = order[depth, j]
                    order[depth, j] = order[depth, j - 1]
                    order[depth, j - 1] = t
                    j -= 1
            pos[depth] = -1
            need_expand = False
        pos[depth] += 1
        if pos[depth] >= n_a:
            depth -= 1
            continue
        i = order[depth, pos[depth]]
        if cb[depth, i] >= best_cost[0]:
            depth -= 1  # children are sorted: the rest are no better
            continue
        nodes += 1
        if nodes > node_limit:
            return nodes, False
        seq[depth] = i
        x1 = cx[depth, i]
        c1 = cost[depth] + _cost(rcode, x1, r)
        if x1 < x_min or x1 > x_max or depth == steps - 1:
            if c1 < best_cost[0]:
                best_cost[0] = c1
                for j in range(depth + 1):
                    best_seq[j] = seq[j]
                for j in range(depth + 1, steps):
                    best_seq[j] = -1  # after the end: any voltage
            continue
        xs[depth + 1] = x1
        vs[depth + 1] = cv[depth, i]
        cost[depth + 1] = c1
        depth += 1
        need_expand = True
    return nodes, True


def best_sequence(params, integrator: str, reward: str, voltages, steps: int, incumbent=None,
                  node_limit: int = 500_000_000):
    """Exact maximum of the total reward over voltage sequences, by branch and bound.

    Parameters
    ----------
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.dynamics.INTEGRATORS`.
    voltages : tuple of float
        Allowed voltages (V), sorted.
    reward : str
        ``quadratic``, ``tent`` or ``sparse``.
    steps : int
        Horizon.
    incumbent : sequence of float, optional
        A known sequence; its cost (plus 1e-9) seeds the search, which then only looks
        for strictly better ones.
    node_limit : int
        Give up (``complete = False``) after this many nodes.

    Returns
    -------
    voltages : list of float
        Optimal sequence (steps after an exit repeat the last voltage); ``None`` if the
        incumbent could not be beaten (then the incumbent is optimal).
    cost : float
        Its total cost (minus the total reward) over the steps played.
    nodes : int
        Nodes visited.
    complete : bool
        Whether the search finished (a proof of optimality).
    """
    from cartpos.dynamics import integrator_code
    from cartpos.rewards import reward_code

    rcode = reward_code(reward)
    if rcode < 0:
        raise UnknownNameError(f"the optimum knows the built-in rewards only, got {reward!r}")
    code = integrator_code(integrator)
    A, B = discrete_model(params, integrator)
    volts = np.asarray(voltages, dtype=float)
    a, lo, hi = horizon_tables(A, B, steps, float(volts.min()), float(volts.max()))
    best_cost = np.array([np.inf])
    if incumbent is not None:
        best_cost[0] = _cost_of(incumbent, params, integrator, reward) + 1e-9
    best_seq = np.full(steps, -2, dtype=np.int64)
    p = params
    nodes, complete = _dfs(rcode, code, p.x0, p.v0, int(steps), volts, p.dt, p.alpha, p.beta,
                           *p.zoh, p.target, p.x_min, p.x_max, a, lo, hi, best_cost,
                           best_seq, int(node_limit))
    if best_seq[0] == -2:
        return None, float(best_cost[0]), int(nodes), bool(complete)
    out: list[float] = []
    for i in best_seq:
        out.append(float(volts[i]) if i >= 0 else out[-1])
    return out, float(best_cost[0]), int(nodes), bool(complete)


def _cost_of(seq, params, integrator, reward) -> float:
    from cartpos.rollout import rollout

    seq = list(seq)
    ro = rollout(lambda x, v, k: seq[k], params, integrator, len(seq), reward=reward)
    return -float(ro.rewards.sum())

"""Compiled depth-first searches over voltage sequences (numba, ``cache=True``, no fastmath).

Both searches walk the voltages of each step in time order, evaluate every position with
:func:`step` (operation for operation :func:`cartpos.core.dynamics.advance`, so a leaf is scored in
the simulator's own arithmetic; a test checks the two agree to the bit) and cut a branch only
with a *valid* bound:

* :func:`reward_dfs`: branch and bound for the best total of a built-in reward;
* :func:`band_dfs`: is there a sequence that stays in the bounds and, from step ``k`` on,
  within ``band`` of ``r``?

Interval prediction
-------------------
From the state ``(x, v)`` at step ``j`` the position ``m`` steps later is
``x + a[m] v + sum_i g[m, i] V_i``; with every future voltage free in ``[min V, max V]`` it lies
in ``[x + a[m] v + lo[m], x + a[m] v + hi[m]]`` (tables of
:func:`cartpos.control.optimal.search.horizon_tables`). Every interval is widened by :data:`SLACK`
times the size of the numbers involved, far above the rounding of 50 float64 steps (about
1e-14 relative), so a cut never removes a sequence that the simulator would accept.

Both kernels live in one file because numba's on-disk cache checks only the file of the
function it caches.
"""

from __future__ import annotations

import numpy as np
from numba import njit

SLACK = 1e-9
"""Relative widening of every predicted interval, covering the rounding of the prediction."""


@njit(cache=True)
def step(code, x, v, V, dt, alpha, beta, xv, xV, vv, vV):
    """One step of integrator ``code``: the formulas of :func:`cartpos.core.dynamics.advance`."""
    if code == 0:
        return x + dt * v, v + dt * (alpha * v + beta * V)
    if code == 1:
        v1 = v + dt * (alpha * v + beta * V)
        return x + dt * v1, v1
    if code == 2:
        return x + xv * v + xV * V, vv * v + vV * V
    v1 = v + (alpha * v + beta * V)
    return x + dt * v1, v1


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
def _interval(x, v, m, a, lo, hi):
    # the widened interval of the position m steps after (x, v)
    base = x + a[m] * v
    s = SLACK * (1.0 + abs(x) + abs(a[m] * v) + max(abs(lo[m]), abs(hi[m])))
    return base + lo[m] - s, base + hi[m] + s


@njit(cache=True)
def _tail_bound(rcode, x, v, left, r, a, lo, hi, x_min, x_max):
    # lower bound on the cost of steps k+1..k+left given (x, v) at step k
    total = 0.0
    for m in range(1, left + 1):
        xl, xh = _interval(x, v, m, a, lo, hi)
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
def reward_dfs(rcode, code, x0, v0, steps, volts, dt, alpha, beta, xv, xV, vv, vV, r, x_min,
               x_max, a, lo, hi, best_cost, best_seq, node_limit):
    """Branch and bound on the total cost (minus the reward) of built-in reward ``rcode``.

    ``best_cost[0]`` (in: the cost to beat; out: the best found) and ``best_seq`` (voltage
    indices; ``-1`` after the episode's end, ``-2`` if nothing beat the start) are updated in
    place. Returns ``(nodes, complete)``; ``complete`` is a proof that nothing is better.
    """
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
    need_expand = True
    while depth >= 0:
        if need_expand:
            # evaluate the children of the node at `depth`
            x, v = xs[depth], vs[depth]
            left = steps - depth - 1
            for i in range(n_a):
                x1, v1 = step(code, x, v, volts[i], dt, alpha, beta, xv, xV, vv, vV)
                c1 = cost[depth] + _cost(rcode, x1, r)
                cx[depth, i] = x1
                cv[depth, i] = v1
                if x1 < x_min or x1 > x_max or left == 0:
                    cb[depth, i] = c1  # leaf: the episode ends here
                else:
                    cb[depth, i] = c1 + _tail_bound(rcode, x1, v1, left, r, a, lo, hi, x_min,
                                                    x_max)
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


@njit(cache=True)
def band_dfs(code, x0, v0, steps, k, volts, dt, alpha, beta, xv, xV, vv, vV, r, band, x_min,
             x_max, a, lo, hi, node_limit, out_seq):
    """Search a sequence in bounds at steps ``1..steps`` with ``|x_j - r| <= band`` for ``j >= k``.

    The state at step 0 is not checked (the caller checks ``x0`` when ``k = 0``). Children
    that break a constraint now, or whose predicted interval misses the constraint of any
    later step, are cut; the rest are tried nearest first (the position they coast to under
    ``V = 0``). Returns ``(status, nodes)``: status 1 found (indices in ``out_seq``), 0 none
    exists (the search is exhaustive: a proof), -1 stopped at ``node_limit`` nodes.
    """
    n_a = volts.size
    blo = max(x_min, r - band)
    bhi = min(x_max, r + band)
    xs = np.zeros(steps + 1)
    vs = np.zeros(steps + 1)
    seq = np.zeros(steps, dtype=np.int64)
    order = np.zeros((steps, n_a), dtype=np.int64)
    nchild = np.zeros(steps, dtype=np.int64)
    pos = np.zeros(steps, dtype=np.int64)
    cx = np.zeros((steps, n_a))
    cv = np.zeros((steps, n_a))
    key = np.zeros(n_a)
    xs[0], vs[0] = x0, v0
    nodes = 0
    depth = 0
    need_expand = True
    while depth >= 0:
        if need_expand:
            x, v = xs[depth], vs[depth]
            j = depth + 1
            left = steps - j
            cnt = 0
            for i in range(n_a):
                x1, v1 = step(code, x, v, volts[i], dt, alpha, beta, xv, xV, vv, vV)
                if x1 < x_min or x1 > x_max:
                    continue
                if j >= k and not abs(x1 - r) <= band:
                    continue
                ok = True
                for m in range(1, left + 1):
                    xl, xh = _interval(x1, v1, m, a, lo, hi)
                    if j + m >= k:
                        if xh < blo or xl > bhi:
                            ok = False
                            break
                    elif xh < x_min or xl > x_max:
                        ok = False
                        break
                if not ok:
                    continue
                cx[depth, cnt] = x1
                cv[depth, cnt] = v1
                order[depth, cnt] = i
                key[cnt] = abs(x1 + a[left] * v1 - r)
                cnt += 1
            for p in range(1, cnt):  # insertion sort of the children by key
                q = p
                while q > 0 and key[q] < key[q - 1]:
                    key[q], key[q - 1] = key[q - 1], key[q]
                    order[depth, q], order[depth, q - 1] = order[depth, q - 1], order[depth, q]
                    cx[depth, q], cx[depth, q - 1] = cx[depth, q - 1], cx[depth, q]
                    cv[depth, q], cv[depth, q - 1] = cv[depth, q - 1], cv[depth, q]
                    q -= 1
            nchild[depth] = cnt
            pos[depth] = -1
            need_expand = False
        pos[depth] += 1
        if pos[depth] >= nchild[depth]:
            depth -= 1
            continue
        nodes += 1
        if nodes > node_limit:
            return -1, nodes
        p = pos[depth]
        seq[depth] = order[depth, p]
        if depth + 1 == steps:
            for jj in range(steps):
                out_seq[jj] = seq[jj]
            return 1, nodes
        xs[depth + 1] = cx[depth, p]
        vs[depth + 1] = cv[depth, p]
        depth += 1
        need_expand = True
    return 0, nodes

"""An independent check of the optimum: every voltage sequence, in exact arithmetic.

:func:`exhaustive_reference` shares no code with the solvers of :mod:`cartpos.control.optimal` nor
with :mod:`cartpos.core.dynamics`: it writes the four integrators and the paper's three rewards
from their equations, reads the cart's parameters and voltages as the decimals they print as,
and follows *every* sequence of a short horizon, merging equal states (level by level, so the
cost is at most ``len(voltages) ** steps`` states). The trajectories are exact
(:class:`fractions.Fraction`) for ``euler``, ``semi-implicit`` and ``paper-code``; ``exact``
has the irrational coefficients ``exp(alpha dt)``, so it is computed with :mod:`mpmath` at
60 significant digits. Thresholds and rewards are evaluated at the correctly rounded float64
of each exact position.

Float64 and exact arithmetic agree except where a position lies within :data:`TIE` of a
threshold (a band edge, a reward's edge, a bound). There either answer is right for some
rounding, so every such comparison is resolved both ways, and the reference returns, for each
quantity, an interval that must contain the simulator's answer: the optimistic resolution
for one end; for the other, the pessimistic one for the rewards' edges (and any path with a
tie at the track's bounds left out). Where no tie occurs the two ends are equal. Rest is
defined in the exact model, so it needs no interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

TIE = 1e-9
"""Relative distance to a threshold within which float64 may decide either way."""

REFERENCE_REWARDS: tuple[str, ...] = ("quadratic", "tent", "sparse")
"""The paper's rewards, as :func:`exhaustive_reference` writes them."""

REFERENCE_BANDS: dict[str, str] = {"0.1": "1/10", "1": "1"}
"""Bands of the minimum times (m), keyed as in ``cartpos optimal --json``."""


@dataclass(frozen=True)
class Reference:
    """What :func:`exhaustive_reference` found.

    Attributes
    ----------
    min_time : dict of str to tuple
        By band key: ``(lower, upper)`` bounds on the simulator's minimum time (``None`` for
        ``lower``: impossible; ``None`` for ``upper``: no tie-free sequence achieves any ``k``).
    best : dict of str to tuple of float
        By reward: ``(lower, upper)`` bounds on the simulator's best total.
    rest : int or None
        The first step at exactly ``r`` with ``v = 0`` in the model (rational integrators;
        ``None`` if impossible or for ``exact``).
    rest_gap : float or None
        ``exact`` only: the smallest ``|x_k - r| + |v_k|`` over every reachable state from
        which ``V = 0`` may hold the cart (0 would mean rest).
    states : int
        States visited.
    arithmetic : str
        ``"fraction"`` or ``"mpmath-60"``.
    """

    min_time: dict
    best: dict
    rest: int | None
    rest_gap: float | None
    states: int
    arithmetic: str


def _side(x: float, t: float, margin: float) -> int:
    """-1 below ``t``, +1 above, 0 within ``margin`` of ``t``."""
    if x < t - margin:
        return -1
    if x > t + margin:
        return 1
    return 0


class _Cart:
    """The model written from the equations, in one number system.

    Each integrator is linear without a constant term, so its one-step map is
    ``(x', v') = A (x, v) + B V``, with ``A`` and ``B`` read off :meth:`equations` applied to
    unit vectors. In the rational case every state at step ``k`` is a pair of integers over
    the common denominator ``D0 s^k`` (``s`` clears the denominators of ``A`` and ``B V``), so
    equal states are equal integers; ``exact`` runs the same map in 60-digit floats. Each
    threshold is decided on the correctly rounded float64 of the exact position (an error of
    about 1e-16 relative, far inside the tie margin).
    """

    def __init__(self, params, integrator: str, voltages):
        self.integrator = integrator
        self.rational = integrator != "exact"
        if self.rational:
            self.num = lambda value: Fraction(repr(float(value)))
            self.arithmetic = "fraction"
        else:
            import mpmath

            self.mp = mpmath
            self.num = lambda value: mpmath.mpf(repr(float(value)))
            self.arithmetic = "mpmath-60"
        n = self.num
        self.a, self.b, self.h = n(params.alpha), n(params.beta), n(params.dt)
        self.r, self.lo, self.hi = n(params.target), n(params.x_min), n(params.x_max)
        volts = [n(V) for V in voltages]
        self.zero_allowed = any(V == 0 for V in volts)
        zero, one = n(0.0), n(1.0)
        col_x, col_v, col_u = (self.equations(*e) for e in ((one, zero, zero),
                                                             (zero, one, zero),
                                                             (zero, zero, one)))
        A = [[col_x[0], col_v[0]], [col_x[1], col_v[1]]]
        bv = [(col_u[0] * V, col_u[1] * V) for V in volts]
        x0, v0 = n(params.x0), n(params.v0)
        if self.rational:
            s = math.lcm(*(c.denominator for c in (*A[0], *A[1], *(c for p in bv for c in p))))
            self.s, self.d0 = s, math.lcm(x0.denominator, v0.denominator)
            self.A = [[int(c * s) for c in row] for row in A]
            self.bv = [(int(p * s), int(q * s)) for p, q in bv]
            self.start = (int(x0 * self.d0), int(v0 * self.d0))
        else:
            self.s, self.d0, self.A, self.bv, self.start = 1, 1, A, bv, (x0, v0)
        self.fr, self.flo, self.fhi = float(params.target), float(params.x_min), float(
            params.x_max)
        self.margin = TIE * max(1.0, abs(self.fr) + 1.0, abs(self.flo), abs(self.fhi))

    def equations(self, x, v, V):
        """One step of the integrator, as the paper and :mod:`cartpos.core.dynamics` state it."""
        a, b, h = self.a, self.b, self.h
        if self.integrator == "euler":
            return x + h * v, v + h * (a * v + b * V)
        if self.integrator == "semi-implicit":
            v1 = v + h * (a * v + b * V)
            return x + h * v1, v1
        if self.integrator == "paper-code":
            v1 = v + (a * v + b * V)
            return x + h * v1, v1
        e = self.mp.expm1(a * h)  # zero-order hold: the exact solution over the step
        return x + (e / a) * v + (b * (e / a - h) / a) * V, (1 + e) * v + (b * e / a) * V

    def position(self, X, D) -> float:
        """The correctly rounded float64 of the position ``X / D``."""
        return X / D if self.rational else float(X)

    def inside(self, X, D) -> bool:
        """Whether ``X / D`` lies exactly within the track."""
        if not self.rational:
            return self.lo <= X <= self.hi
        lo, hi = self.lo, self.hi
        return lo.numerator * D <= X * lo.denominator and X * hi.denominator <= hi.numerator * D

    def at_rest(self, X, W, D) -> bool:
        """Whether the state is exactly ``(r, 0)`` (rational case)."""
        return W == 0 and X * self.r.denominator == self.r.numerator * D

    def rewards(self, x: float) -> list[tuple[float, float]]:
        """``(pessimistic, optimistic)`` value of each reward at position ``x`` (m)."""
        r = self.fr
        d = abs(x - r)
        q = -(d * d)
        t = (r / 2 - d) if r / 2 < x < 3 * r / 2 else 0.0  # continuous at its edges
        s1 = _side(d, 0.1, self.margin)
        if s1 < 0:
            sp = (5.0, 5.0)
        elif s1 == 0:
            sp = (1.0, 5.0)
        else:
            sp = {-1: (1.0, 1.0), 0: (0.0, 1.0), 1: (0.0, 0.0)}[_side(d, 1.0, self.margin)]
        return [(q, q), (t, t), sp]

    def track(self, x: float) -> int:
        """1 inside the track, -1 outside, 0 within the tie margin of a bound."""
        below = _side(x, self.flo, self.margin)
        above = _side(x, self.fhi, self.margin)
        if below < 0 or above > 0:
            return -1
        if below > 0 and above < 0:
            return 1
        return 0

    def band(self, x: float, band: float) -> int:
        """1 within ``band`` (m) of ``r``, -1 outside, 0 within the tie margin."""
        return -_side(abs(x - self.fr), band, self.margin)


def _merge(nodes: dict, key, node: list) -> None:
    old = nodes.get(key)
    if old is None:
        nodes[key] = node
        return
    for i in range(len(node[0])):
        old[0][i] = _max(old[0][i], node[0][i])
        old[1][i] = _max(old[1][i], node[1][i])
    for i in range(len(node[2])):
        old[2][i] = min(old[2][i], node[2][i])
        old[3][i] = _min(old[3][i], node[3][i])
    old[4] = old[4] or node[4]


def _max(a, b):
    return b if a is None else a if b is None else max(a, b)


def _min(a, b):
    return b if a is None else a if b is None else min(a, b)


def exhaustive_reference(params, integrator: str, voltages, steps: int) -> Reference:
    """Minimum times, rest and best totals over *every* voltage sequence of ``steps`` steps.

    Parameters
    ----------
    params : CartParams
        The cart and task (any object with its fields).
    integrator : str
        ``euler``, ``semi-implicit``, ``paper-code`` or ``exact``.
    voltages : sequence of float
        The voltage set (V).
    steps : int
        Horizon; the cost grows as ``len(voltages) ** steps`` (keep it to about 1e5).

    Returns
    -------
    Reference
        Intervals that must contain :mod:`cartpos.control.optimal`'s answers (see the module
        docstring).
    """
    if integrator != "exact":
        return _search(_Cart(params, integrator, voltages), int(steps))
    try:
        import mpmath
    except ImportError:  # pragma: no cover - mpmath comes with the test extra
        raise ImportError("exhaustive_reference for 'exact' needs mpmath "
                          "(pip install -e '.[test]')") from None
    with mpmath.workdps(60):
        return _search(_Cart(params, integrator, voltages), int(steps))


class _Found:
    """What a search has found so far: the best totals' bounds, the first rest, the gap.

    ``best_lo[i]`` / ``best_hi[i]`` bound reward ``i``'s best total (``None``: none yet),
    ``rest`` is the first step at which a node is exactly at rest on the target, ``gap`` the
    smallest distance from rest seen (float arithmetic), ``visited`` the nodes made.
    """

    def __init__(self) -> None:
        self.best_lo: list = [None] * 3
        self.best_hi: list = [None] * 3
        self.rest: int | None = None
        self.gap: float | None = None
        self.visited = 1

    def episode_end(self, nlo: list, nhi: list, ended: bool) -> None:
        """A node where the episode may end: its totals bound the best (lows if it ends)."""
        for i in range(3):
            if ended:
                self.best_lo[i] = _max(self.best_lo[i], nlo[i])
            self.best_hi[i] = _max(self.best_hi[i], nhi[i])

    def check_rest(self, cart: _Cart, level_nodes: dict, k: int, D, steps: int) -> None:
        """Note the nodes of step ``k`` that are at rest (or their distance from it)."""
        if not (cart.zero_allowed or k == steps):
            return
        for (X, W), node in level_nodes.items():
            if not node[4]:
                continue
            if cart.rational:
                if self.rest is None and cart.at_rest(X, W, D):
                    self.rest = k
            else:
                d = float(abs(X - cart.r) + abs(W))
                self.gap = d if self.gap is None else min(self.gap, d)


def _search(cart: _Cart, steps: int) -> Reference:
    """Expand every voltage sequence of ``steps`` steps, merging equal states (see module)."""
    bands = [float(Fraction(b)) for b in REFERENCE_BANDS.values()]
    D = cart.d0
    nodes = {cart.start: _start_node(cart, bands, D)}
    found = _Found()
    found.check_rest(cart, nodes, 0, D, steps)
    for k in range(1, steps + 1):
        D1 = D * cart.s
        nodes = _next_level(cart, nodes, k, steps, (D, D1), bands, found)
        D = D1
        if found.rest is None:
            found.check_rest(cart, nodes, k, D, steps)
    return _reference(cart, nodes, steps, found)


def _start_node(cart: _Cart, bands: list[float], D) -> list:
    """The start's node.

    A node is ``[reward lows, reward highs, band last-out (optimistic), (pessimistic),
    exact-in]``.
    """
    x0 = cart.position(cart.start[0], D)
    klo, khi = [], []
    for b in bands:
        s = cart.band(x0, b)
        klo.append(-1 if s >= 0 else 0)
        khi.append(-1 if s > 0 else 0)
    return [[0.0] * 3, [0.0] * 3, klo, khi, True]


def _next_level(cart: _Cart, nodes: dict, k: int, steps: int, scales: tuple, bands: list,
                found: _Found) -> dict:
    """The nodes of step ``k``: every node of step ``k - 1`` under every voltage, merged."""
    D, D1 = scales
    (a00, a01), (a10, a11) = cart.A
    nxt: dict = {}
    for (X, W), node in nodes.items():
        fx_part, fv_part = a00 * X + a01 * W, a10 * X + a11 * W
        for bx, bw in cart.bv:
            X1, W1 = fx_part + bx * D, fv_part + bw * D
            child = _child(cart, node, (X1, W1, D1), k, steps, bands, found)
            if child is not None:
                _merge(nxt, (X1, W1), child)
    return nxt


def _child(cart: _Cart, node: list, state: tuple, k: int, steps: int, bands: list,
           found: _Found) -> list | None:
    """The node reached from ``node`` at ``state = (X1, W1, D1)`` (``None``: off the track)."""
    rlo, rhi, lo_k, hi_k, exact_in = node
    X1, _W1, D1 = state
    fx = cart.position(X1, D1)
    found.visited += 1
    vals = cart.rewards(fx)
    nlo = [None if a is None else a + p for a, (p, _o) in zip(rlo, vals, strict=True)]
    nhi = [a + o for a, (_p, o) in zip(rhi, vals, strict=True)]
    where = cart.track(fx)
    if where <= 0 or k == steps:  # the episode may end here
        found.episode_end(nlo, nhi, where < 0 or k == steps)
    if where < 0:
        return None
    if where == 0:
        nlo = [None] * 3
    new_lo, new_hi = [], []
    for b, a_lo, a_hi in zip(bands, lo_k, hi_k, strict=True):
        s = cart.band(fx, b)
        new_lo.append(a_lo if s >= 0 else k)
        new_hi.append(None if where == 0 or a_hi is None else (a_hi if s > 0 else k))
    inside = exact_in and (where > 0 or cart.inside(X1, D1))
    return [nlo, nhi, new_lo, new_hi, inside]


def _reference(cart: _Cart, nodes: dict, steps: int, found: _Found) -> Reference:
    """The search's answer: each band's minimum time (bounds), each reward's best total."""
    min_time = {}
    for j, key in enumerate(REFERENCE_BANDS):
        lows = [n[2][j] for n in nodes.values()]
        highs = [n[3][j] for n in nodes.values() if n[3][j] is not None]
        lo_k = min(lows) + 1 if lows and min(lows) + 1 <= steps else None
        hi_k = min(highs) + 1 if highs and min(highs) + 1 <= steps else None
        min_time[key] = (lo_k, hi_k)
    best = {rw: (float(found.best_lo[i]) if found.best_lo[i] is not None else float("-inf"),
                 float(found.best_hi[i])) for i, rw in enumerate(REFERENCE_REWARDS)}
    return Reference(min_time, best, found.rest, found.gap, found.visited, cart.arithmetic)

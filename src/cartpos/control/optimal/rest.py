"""Rest at the target: the first step at which the cart is exactly at ``r`` with ``v = 0``.

Rest at step ``k`` means ``x_k = r`` and ``v_k = 0`` *exactly in the model*: the cart's
parameters and voltages read as the decimals they print as (``0.2`` is 1/5), the track
``[x_min, x_max]`` respected at steps ``1..k``, and ``V = 0`` then holding the cart there
through the horizon (so ``V = 0`` must be allowed unless ``k`` is the horizon). A returned
sequence is also re-simulated in float64 (:func:`cartpos.control.optimal.verify.rest_ok`, to 1e-9).

Proofs
------
``euler``, ``semi-implicit``, ``paper-code``: the one-step map is rational, so the search
is exact: breadth first over the set of states reachable at each step, with the simulator's
own transition (:func:`cartpos.core.dynamics.transition`) run in :class:`fractions.Fraction`
arithmetic, merging equal states. A state is dropped only when it
leaves the track or when rest is provably out of reach from it, by this theorem: the
velocity obeys ``v' = q v + g V`` with a rational ``q = a/b`` (lowest terms; ``q = 1 + alpha
dt`` or ``1 + alpha``) and ``V = u m`` with a voltage unit ``u`` and integers ``m``. With
``w = v / (g u)``, ``w_{j+n} = 0`` gives ``a^n w_j = -b sum_i m_i a^(n-1-i) b^i``, so
``a^n w_j`` is an integer multiple of ``b`` (``w`` must be a multiple of ``b`` over a power
of ``a``), and ``|q|^n |w_j| <= max|m| (1 - |q|^n) / (1 - |q|)`` with at most ``n`` steps
left. The first step at which ``(r, 0)`` is in the set is the minimum; an empty set proves
that rest is impossible. The search gives up (``proven = False``) beyond
:data:`MAX_REST_STATES` states at one step.

``exact``: ``q = exp(alpha dt)`` is transcendental (Lindemann-Weierstrass, ``alpha dt`` being
a nonzero rational), and ``v_k`` is a polynomial in ``q`` with rational coefficients, so
``v_k = 0`` forces that polynomial to vanish identically; its coefficients are
``v0 + (beta/alpha) V_0``, ``(beta/alpha)(V_i - V_(i-1))`` and ``-(beta/alpha) V_(k-1)``, so
every voltage and ``v0`` are 0 and the cart never moves: rest is possible only at ``k = 0``,
when it starts at rest at ``r``.
"""

from __future__ import annotations

import math
from fractions import Fraction

from cartpos.control.optimal.linear import check_problem
from cartpos.control.optimal.result import OptimumResult
from cartpos.control.optimal.verify import rest_ok
from cartpos.core.dynamics import CartParams, Track, integrator_code, transition

MAX_REST_STATES = 200_000
"""Largest set of exact states kept at one step before the search gives up."""


def decimal(value: float) -> Fraction:
    """The decimal a float prints as, as an exact fraction (``0.2`` -> ``1/5``)."""
    return Fraction(repr(float(value)))


def _unit(values: list[Fraction]) -> Fraction:
    """Largest ``u`` with every value an integer multiple of it (0 if all are 0)."""
    den = math.lcm(*(v.denominator for v in values))
    g = math.gcd(*(int(v * den) for v in values))
    return Fraction(g, den)


class _Model:
    """The exact one-step map of a rational integrator and the rest-reachability test."""

    def __init__(self, params: CartParams, integrator: str, volts):
        self.code = integrator_code(integrator)
        self.a, self.b, self.h = decimal(params.alpha), decimal(params.beta), decimal(params.dt)
        self.r, self.lo, self.hi = (decimal(params.target), decimal(params.x_min),
                                    decimal(params.x_max))
        self.start = (decimal(params.x0), decimal(params.v0))
        self.volts = [decimal(V) for V in volts]
        if integrator == "paper-code":
            self.q, gain = 1 + self.a, self.b
        else:
            self.q, gain = 1 + self.a * self.h, self.h * self.b
        unit = _unit(self.volts)
        assert unit > 0, "a checked voltage set holds a nonzero voltage"
        self.scale = gain * unit  # velocity per unit of m
        self.m_max = max(abs(V) for V in self.volts) / unit
        # the rational integrators use no zero-order-hold coefficients
        self.track = Track(self.code, self.h, self.a, self.b, 0, 0, 0, 0, self.lo, self.hi)

    def step(self, x: Fraction, v: Fraction, V: Fraction) -> tuple[Fraction, Fraction, bool]:
        """The simulator's own transition (:func:`cartpos.core.dynamics.transition`), on fractions.

        Returns ``(x', v', off)``, ``off`` whether ``x'`` left the track.
        """
        return transition(self.track, x, v, V)

    def can_rest(self, v: Fraction, left: int) -> bool:
        """Necessary condition (the theorem above) for ``v = 0`` within ``left`` steps."""
        if v == 0:
            return True
        if left == 0:
            return False
        w = v / self.scale
        qa, qb = self.q.numerator, self.q.denominator
        if qa != 0:
            d = (w / qb).denominator
            g = math.gcd(d, qa)
            while g > 1:
                d //= g
                g = math.gcd(d, qa)
            if d != 1:
                return False
        aq = abs(self.q)
        qn = aq**left
        return qn * abs(w) <= self.m_max * (1 - qn) / (1 - aq)


def _exact_search(params: CartParams, integrator: str, volts, steps: int):
    """``(status, k, voltages)``: status ``"found"``, ``"impossible"`` or ``"limit"``."""
    model = _Model(params, integrator, volts)
    rest = (model.r, Fraction(0))
    zero_ok = Fraction(0) in model.volts
    if not model.can_rest(model.start[1], steps):
        return "impossible", None, None
    levels: list[dict] = [{model.start: None}]
    for k in range(steps + 1):
        cur = levels[-1]
        if rest in cur and (zero_ok or k == steps):
            seq: list[float] = []
            state = rest
            for level in range(k, 0, -1):
                state, V = levels[level][state]
                seq.append(float(V))
            seq.reverse()
            return "found", k, seq + [0.0] * (steps - k)
        if k == steps or not cur:
            break
        nxt: dict = {}
        left = steps - k - 1
        for state in cur:
            for V in model.volts:
                x1, v1, off = model.step(*state, V)
                if off or (x1, v1) in nxt:
                    continue
                if model.can_rest(v1, left):
                    nxt[(x1, v1)] = (state, V)
        if len(nxt) > MAX_REST_STATES:
            return "limit", k + 1, None
        levels.append(nxt)
    return "impossible", None, None


LINDEMANN = ("exact: q = exp(alpha dt) is transcendental (Lindemann-Weierstrass), so v_k = 0 "
             "forces every voltage and v0 to 0 and the cart never moves")


def rest_time(params: CartParams, integrator: str, voltages=None, steps: int = 50
              ) -> OptimumResult:
    """Smallest ``k`` at which the cart is exactly at ``r`` with ``v = 0`` and can stay there.

    Parameters
    ----------
    params : CartParams
        The cart and task.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    voltages : sequence of float, optional
        Allowed voltages (default ``voltage_grid()``).
    steps : int
        Horizon.

    Returns
    -------
    OptimumResult
        ``value`` the step ``k`` (``None``: impossible within ``steps``), ``voltages`` a
        sequence achieving it, ``proven``, ``bound`` and ``note`` (the theorem, when one is
        used). See the module docstring for the definition and the proofs.
    """
    from cartpos.learn.train_config import voltage_grid

    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    if integrator == "exact":
        at_rest = (decimal(params.x0) == decimal(params.target) and params.v0 == 0.0
                   and 0.0 in volts)
        if not at_rest:
            return OptimumResult(None, None, True, None, "theorem", LINDEMANN)
        return OptimumResult(0, (0.0,) * steps, True, 0, "theorem", LINDEMANN)
    status, k, seq = _exact_search(params, integrator, volts, steps)
    method = "exact-rational-search"
    if status == "limit":
        return OptimumResult(None, None, False, k, method,
                             f"more than {MAX_REST_STATES} exact states at step {k}")
    if status == "impossible":
        return OptimumResult(None, None, True, None, method)
    note = None if rest_ok(seq, params, integrator, k) else (
        "exact in the model, but the float64 re-simulation is more than 1e-9 from rest")
    return OptimumResult(k, tuple(seq), True, k, method, note)

"""Best totals of any reward of the transition, where no bound on the reward is known.

A reward spec other than the built-in three (``module:function``, a registered name, an
``expr:`` expression, see :func:`cartpos.rewards.transition_reward`) is a black box: nothing
bounds what it pays. So its optimum is proven only by looking at every sequence, directly
(:func:`exhaustive`, for short horizons) or through a finite graph of states
(:class:`cartpos.optimal.lattice.StateGraph`); otherwise :func:`beam` finds a good sequence
and no bound is claimed.
"""

from __future__ import annotations

import math

from cartpos.dynamics import CartParams, advance, integrator_code
from cartpos.errors import ParameterError

EXHAUSTIVE_LEAVES = 200_000
"""Largest ``len(voltages) ** steps`` searched exhaustively."""

BEAM_WIDTH = 200
"""Partial sequences kept per step by :func:`beam`."""


def _scorer(score, params: CartParams, name: str):
    r, dt = params.target, params.dt

    def checked(x, v, V, x1, v1):
        val = float(score(x, v, V, x1, v1, r, dt))
        if not math.isfinite(val):
            raise ParameterError(f"{name} is {val!r} at x={x!r}, v={v!r}, V={V!r}")
        return val

    return checked


def _children(params: CartParams, integrator: str, volts, score, name: str):
    """``expand(x, v) -> [(V, x1, v1, reward, left_track)]`` in the simulator's arithmetic."""
    code, p, zoh = integrator_code(integrator), params, params.zoh
    rate = _scorer(score, params, name)

    def expand(x, v):
        out = []
        for V in volts:
            x1, v1 = advance(code, x, v, V, p.dt, p.alpha, p.beta, *zoh)
            out.append((V, x1, v1, rate(x, v, V, x1, v1), x1 < p.x_min or x1 > p.x_max))
        return out

    return expand


def _pad(seq: tuple, steps: int) -> list[float]:
    return list(seq) + [seq[-1]] * (steps - len(seq))


def exhaustive(params: CartParams, integrator: str, score, volts, steps: int,
               name: str = "reward") -> tuple[float, list[float]]:
    """Best total over *every* sequence (depth first, prefixes shared): ``(total, voltages)``."""
    expand = _children(params, integrator, [float(V) for V in volts], score, name)
    best, best_seq = -math.inf, None
    stack = [(0, params.x0, params.v0, 0.0, ())]
    while stack:
        k, x, v, total, seq = stack.pop()
        for V, x1, v1, rew, left in expand(x, v):
            t, s2 = total + rew, (*seq, V)
            if left or k + 1 == steps:
                if t > best:
                    best, best_seq = t, s2
            else:
                stack.append((k + 1, x1, v1, t, s2))
    return best, _pad(best_seq, steps)


def beam(params: CartParams, integrator: str, score, volts, steps: int, width: int = BEAM_WIDTH,
         name: str = "reward") -> tuple[float, list[float]]:
    """A good sequence (no proof): keep the ``width`` best partial totals at every step."""
    expand = _children(params, integrator, [float(V) for V in volts], score, name)
    best, best_seq = -math.inf, None
    level = [(0.0, params.x0, params.v0, ())]
    for k in range(steps):
        nxt = []
        for total, x, v, seq in level:
            for V, x1, v1, rew, left in expand(x, v):
                t, s2 = total + rew, (*seq, V)
                if left or k + 1 == steps:
                    if t > best:
                        best, best_seq = t, s2
                else:
                    nxt.append((t, x1, v1, s2))
        nxt.sort(key=lambda item: -item[0])
        level = nxt[:width]
    return best, _pad(best_seq, steps)

"""Best totals of any reward of the transition, where no bound on the reward is known.

A reward spec other than the built-in three (``module:function``, a registered name, an
``expr:`` expression, see :func:`cartpos.rewards.transition_reward`) is a black box: nothing
bounds what it pays. So its optimum is proven only by looking at every sequence, directly
(:func:`beam` with no width limit, for short horizons) or through a finite graph of states
(:class:`cartpos.control.optimal.lattice.StateGraph`); otherwise :func:`beam` finds a good sequence
and no bound is claimed.
"""

from __future__ import annotations

import math

from cartpos.core.dynamics import CartParams, track_of, transition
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
    track = track_of(params, integrator)
    rate = _scorer(score, params, name)

    def expand(x, v):
        out = []
        for V in volts:
            x1, v1, left = transition(track, x, v, V)
            out.append((V, x1, v1, rate(x, v, V, x1, v1), left))
        return out

    return expand


def _pad(seq: tuple, steps: int) -> list[float]:
    return list(seq) + [seq[-1]] * (steps - len(seq))


def beam(params: CartParams, integrator: str, score, volts, steps: int,
         width: int | None = BEAM_WIDTH, name: str = "reward") -> tuple[float, list[float]]:
    """Best total found keeping the ``width`` best partial totals at every step.

    With ``width=None`` every partial sequence is kept: an exhaustive search (a proof),
    whose cost grows as ``len(volts) ** steps``. Returns ``(total, voltages)``.
    """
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
        if width is not None:
            nxt.sort(key=lambda item: -item[0])
            nxt = nxt[:width]
        level = nxt
    return best, _pad(best_seq, steps)

"""Exact dynamic programming over the simulator's own states, where they form a finite set.

Under ``paper-code`` with ``alpha = -1`` the velocity forgets its past (``v' = beta V``) and
every step moves the cart by ``dt beta V``: if the voltages share a unit, the positions lie on
a finite lattice inside the track. :class:`StateGraph` enumerates the states the *float64
simulator* reaches, breadth first with :func:`cartpos.core.dynamics.transition` from ``(x0, v0)``,
merging bit-identical states; when that set is finite (at most :data:`MAX_LATTICE_STATES`) the whole
problem is a finite graph, and :meth:`StateGraph.best` finds the best total of *any* reward of
the transition ``(x, v, V, x_next, v_next)`` by forward dynamic programming over it, the
episode ending (with that step's reward) when the cart leaves the track.

This is exact in the simulator's arithmetic: no tolerance, no lattice formula, and the state
``(x, v)`` (position and previous velocity, so position and previous voltage here) is all a
transition reward can see. Totals are summed in time order; the reported value is the
re-scored total of the returned sequence.
"""

from __future__ import annotations

import math

from cartpos.core.dynamics import CartParams, track_of, transition
from cartpos.errors import ParameterError

MAX_LATTICE_STATES = 20_000
"""Largest state set enumerated before the graph is given up as not finite."""


def applies(params: CartParams, integrator: str) -> bool:
    """Whether the float states are expected to form a small lattice (paper-code, alpha -1)."""
    return integrator == "paper-code" and params.alpha == -1.0


class StateGraph:
    """The finite graph of simulator states of one cart, integrator and voltage set.

    Parameters
    ----------
    params : CartParams
        The cart.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    voltages : sequence of float
        Allowed voltages (V).
    max_states : int
        Give up (:attr:`finite` False) beyond this many states.

    Attributes
    ----------
    states : list of tuple of float
        ``(x, v)`` of every state reached in bounds (m, m/s); index 0 is the start.
    moves : list of list of tuple
        ``moves[s][i] = (x_next, v_next, t)`` for voltage ``i``: ``t`` is the index of the
        next state, or -1 when the step leaves the track.
    finite : bool
        Whether the enumeration closed within ``max_states``.
    """

    def __init__(self, params: CartParams, integrator: str, voltages,
                 max_states: int = MAX_LATTICE_STATES):
        self.params = params
        self.volts = [float(V) for V in voltages]
        track = track_of(params, integrator)
        p = params
        self.states = [(p.x0, p.v0)]
        index = {self.states[0]: 0}
        self.moves: list[list[tuple[float, float, int]]] = []
        self.finite = True
        s = 0
        while s < len(self.states):
            x, v = self.states[s]
            row = []
            for V in self.volts:
                x1, v1, off = transition(track, x, v, V)
                if off:
                    row.append((x1, v1, -1))
                    continue
                t = index.get((x1, v1))
                if t is None:
                    if len(self.states) >= max_states:
                        self.finite = False
                        return
                    t = index[(x1, v1)] = len(self.states)
                    self.states.append((x1, v1))
                row.append((x1, v1, t))
            self.moves.append(row)
            s += 1

    def best(self, score, steps: int, name: str = "reward") -> tuple[float, list[float]]:
        """Best total of ``score(x, v, V, x_next, v_next, r, dt)`` over ``steps`` steps.

        Returns ``(total, voltages)``; steps after the episode's end repeat its last voltage.
        Raises :class:`~cartpos.errors.ParameterError` if ``score`` is not finite somewhere.
        """
        assert self.finite, "StateGraph.best needs a finite graph"
        p = self.params
        table = []
        for (x, v), row in zip(self.states, self.moves, strict=True):
            rewards = []
            for V, (x1, v1, _t) in zip(self.volts, row, strict=True):
                val = float(score(x, v, V, x1, v1, p.target, p.dt))
                if not math.isfinite(val):
                    raise ParameterError(f"{name} is {val!r} at x={x!r}, v={v!r}, V={V!r}")
                rewards.append(val)
            table.append(rewards)
        value = {0: 0.0}
        parents: list[dict[int, tuple[int, int]]] = []
        best_total, best_end = -math.inf, None
        for k in range(steps):
            new: dict[int, float] = {}
            par: dict[int, tuple[int, int]] = {}
            for s, total in value.items():
                for i, (_x1, _v1, t) in enumerate(self.moves[s]):
                    cand = total + table[s][i]
                    if t < 0 or k == steps - 1:
                        if cand > best_total:
                            best_total, best_end = cand, (k, s, i)
                    elif t not in new or cand > new[t]:
                        new[t], par[t] = cand, (s, i)
            parents.append(par)
            value = new
        k, s, i = best_end
        seq = [self.volts[i]]
        for level in range(k - 1, -1, -1):
            s, i = parents[level][s]
            seq.append(self.volts[i])
        seq.reverse()
        return best_total, seq + [seq[-1]] * (steps - len(seq))

"""Dynamic programming on the position lattice of ``paper-code`` with ``alpha = -1``.

Under ``paper-code`` the velocity update is ``v' = v + (alpha v + beta V)``; with
``alpha = -1`` it forgets the past, ``v' = beta V``, and ``x' = x + dt beta V``. If every
allowed voltage is an integer multiple of a unit ``u`` (``V = u m``), the positions are
``x0 + h n`` with ``h = dt beta u`` and integer ``n``: the reachable set is a finite lattice
inside the bounds, and the state is the lattice index alone. Working in integer units avoids
any float drift; positions are turned into floats (``x0 + h n``) only to evaluate rewards.

Everything here is exact: min-time by forward reachability and backward "can stay in the
band" sets, rest by its closed form (``v_k = 0`` needs ``V_{k-1} = 0``, so the cart must
already be at ``r`` one step earlier), best total reward by backward induction with the
episode ending on leaving the bounds.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from cartpos.rewards import get_reward

REST_TOL = 1e-9
"""Tolerance (m, m/s) of "at r" and "at rest"."""


def voltage_unit(
    voltages: tuple[float, ...], max_den: int = 1000
) -> tuple[float, list[int]] | None:
    """Common unit ``u`` with ``V_i = u m_i`` (integers), or ``None`` if there is none.

    The voltages are read as the decimals they print as (``0.1`` is 1/10).
    """
    fr = [Fraction(repr(v)) for v in voltages]
    if any(f.denominator > max_den for f in fr):
        return None
    den = 1
    for f in fr:
        den = den * f.denominator // np.gcd(den, f.denominator)
    nums = [int(f * den) for f in fr]
    g = 0
    for m in nums:
        g = int(np.gcd(g, abs(m)))
    if g == 0:
        return None
    unit = Fraction(g, den)
    return float(unit), [m // g for m in nums]


def applies(params, integrator: str, voltages) -> bool:
    """Whether the lattice DP is exact here (``paper-code``, ``alpha == -1``, a unit exists)."""
    return (integrator == "paper-code" and params.alpha == -1.0
            and voltage_unit(voltages) is not None)


class Lattice:
    """The lattice of one problem: indices ``n`` with ``x = x0 + h n`` inside the bounds."""

    def __init__(self, params, voltages, steps: int):
        unit, ms = voltage_unit(voltages)
        self.params = params
        self.volts = list(voltages)
        self.ms = ms
        self.steps = steps
        self.h = params.dt * params.beta * unit
        h = self.h
        self.n_lo = int(np.ceil((params.x_min - params.x0) / h - 1e-9))
        self.n_hi = int(np.floor((params.x_max - params.x0) / h + 1e-9))
        self.ns = np.arange(self.n_lo, self.n_hi + 1)
        self.xs = params.x0 + h * self.ns

    def pos(self, n: int) -> float:
        """Float position of lattice index ``n`` (m)."""
        return self.params.x0 + self.h * n

    def reachable(self) -> list[set[int]]:
        """Forward sets ``F_k`` of indices reachable at step ``k`` while staying in bounds."""
        F = [{0}]
        for _ in range(self.steps):
            nxt = {n + m for n in F[-1] for m in self.ms if self.n_lo <= n + m <= self.n_hi}
            F.append(nxt)
        return F

    # ------------------------------------------------------------------ min time
    def min_time(self, band: float):
        """``(k, voltages)``: first step from which the cart can stay within ``band`` of r."""
        r, N = self.params.target, self.steps
        inband = {int(n) for n, x in zip(self.ns, self.xs, strict=True) if abs(x - r) <= band}
        S = [set() for _ in range(N + 1)]  # S[k]: in band at k and able to stay through N
        S[N] = set(inband)
        for k in range(N - 1, -1, -1):
            S[k] = {n for n in inband if any(n + m in S[k + 1] for m in self.ms)}
        F = self.reachable()
        for k in range(N + 1):
            hit = sorted(F[k] & S[k])
            if hit:
                return k, self._path(F, S, k, hit[0])
        return None, None

    def _path(self, F, S, k: int, n_k: int) -> list[float]:
        seq_rev: list[float] = []
        n = n_k
        for j in range(k, 0, -1):  # back to the start through reachable sets
            for m, V in zip(self.ms, self.volts, strict=True):
                if n - m in F[j - 1]:
                    seq_rev.append(V)
                    n -= m
                    break
        seq = seq_rev[::-1]
        n = n_k
        for j in range(k, self.steps):  # stay in the band
            for m, V in zip(self.ms, self.volts, strict=True):
                if n + m in S[j + 1]:
                    seq.append(V)
                    n += m
                    break
        return seq

    def rest(self):
        """``(k, voltages)``: first step at ``r`` with zero velocity, staying there; or ``None``.

        ``v_k = beta V_{k-1}`` is zero only after a ``V = 0`` step, so rest at ``k`` means the
        cart was already at ``r`` at step ``k - 1`` (or starts there at rest, ``k = 0``).
        """
        p, N = self.params, self.steps
        if abs(p.x0 - p.target) <= REST_TOL and abs(p.v0) <= REST_TOL:
            return 0, [0.0] * N if 0.0 in self.volts else None
        if 0.0 not in self.volts:
            return None, None
        target = [int(n) for n, x in zip(self.ns, self.xs, strict=True)
                  if abs(x - p.target) <= REST_TOL]
        if not target:
            return None, None
        F = self.reachable()
        for j in range(N):
            if target[0] in F[j]:
                S = [{target[0]}] * (N + 1)
                seq = self._path(F, S, j, target[0])
                return j + 1, seq
        return None, None

    # ------------------------------------------------------------------ best reward
    def best_reward(self, reward: str):
        """``(value, voltages)``: best total reward over the horizon, by backward induction."""
        rfn = get_reward(reward)
        p, N = self.params, self.steps
        lo, hi = self.n_lo, self.n_hi
        size = hi - lo + 1
        W = np.zeros(size)  # value-to-go after step N: 0
        choice = np.zeros((N, size), dtype=np.int64)
        for _k in range(N - 1, -1, -1):
            Wn = np.full(size, -np.inf)
            ck = choice[_k]
            for idx in range(size):
                n = lo + idx
                for a, m in enumerate(self.ms):
                    n2 = n + m
                    val = float(rfn(self.pos(n2), p.target))
                    if lo <= n2 <= hi:
                        val += W[n2 - lo]
                    if val > Wn[idx]:
                        Wn[idx], ck[idx] = val, a
            W = Wn
        seq: list[float] = []
        n = 0
        for k in range(N):
            a = int(choice[k, n - lo])
            seq.append(self.volts[a])
            n += self.ms[a]
            if not lo <= n <= hi:
                seq += [self.volts[a]] * (N - k - 1)
                break
        return float(W[0 - lo]), seq

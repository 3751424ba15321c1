"""When the Q-table's states are known to fill a small bounded range: the dense table.

The compiled kernels find a state's row through an open-addressing hash table over its key
pair (:mod:`cartpos.learn.engine.kernels`). When every state a run can store is known before
it starts to be one of a few cells of the track, the kernels index the table's slots by the
cell directly instead (no hash, no probe: the kernels' dense specialisation). Rows are still
numbered in first-visit order and the stored keys are the same pairs, so the outputs are the
hash table's to the bit. Off the track a round ends, and no state off it is stored (unless
``on_leave = "bootstrap"``, which stores the state left to: such runs keep the hash table).

Two state spaces qualify (position only, no velocity in the key):

``bins:W`` and ``round:W``
    A stored state lies on the track ``[x_min, x_max]``; its key
    :func:`~cartpos.core.keying.state_key` is a monotone function of the position (a
    correctly rounded subtraction, division and addition each are), so it lies between the
    keys of ``x_min`` and ``x_max``: cell ``k1 - key(x_min)``.
``exact`` on ``paper-code`` with ``alpha = -1``
    The velocity forgets its past (``v' = v + (-v + beta V) = beta V``) and the position moves
    by ``dt beta V``; when the start and every such move are integers (exactly, in floats) the
    positions are integers, and on the track one of ``floor(x_max) - ceil(x_min) + 1``: cell
    ``x - ceil(x_min)``.

The kernels check each stored state's cell (in range; an integer position for the second
kind) and, should one ever fail, the chunk is trained again on the hash table
(:func:`cartpos.learn.engine.batch.train_batch`), so a wrong guess here costs time, never bits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from cartpos.core.keying import parse_keying, state_key
from cartpos.learn.train_config import TrainConfig, variant_codes

DENSE_TABLE_CELLS = 1 << 16
"""Most cells a dense table may have (one 16-byte slot each: 1 MiB per worker)."""

_BOOTSTRAP_ON_LEAVE = 2
"""Position of ``on_leave`` in :func:`cartpos.learn.train_config.variant_codes`."""

_EXACT_INT = 2.0 ** 52
"""Integers below this magnitude are exact floats, and so are their sums and differences
while they stay below it (every position here lies on a track far shorter)."""


def _integral(y: float) -> bool:
    return math.isfinite(y) and y == math.floor(y) and abs(y) < _EXACT_INT


def integer_positions(integrator: str, alpha: float, beta: float, dt: float, x0: float,
                      v0: float, voltages: Sequence[float]) -> bool:
    """Whether every position of a run is an integer (m), as floats compute them.

    True for ``paper-code`` with ``alpha = -1`` when ``x0`` (m), ``v0`` (m/s) and, for every
    voltage ``V`` (V), ``beta V`` and ``dt (beta V)`` are integers: then each step's velocity
    is exactly ``beta V`` and the position moves by the integer ``dt (beta V)``.

    >>> integer_positions("paper-code", -1.0, 10.0, 0.2, 0.0, 0.0, (-5.0, 0.0, 5.0))
    True
    >>> integer_positions("paper-code", -1.0, 10.0, 0.1, 0.0, 0.0, (-5.0, 0.5, 5.0))
    False
    """
    if integrator != "paper-code" or alpha != -1.0:
        return False
    if not (_integral(x0) and _integral(v0)):
        return False
    return all(_integral(beta * V) and _integral(dt * (beta * V)) for V in voltages)


def dense_cells(c: TrainConfig) -> tuple[int, int] | None:
    """``(base, cells)`` of ``c``'s dense table, or None when it needs the hash table.

    ``base`` is the key (bins, rounded) or the position (exact integer positions, m) of cell
    0; ``cells`` how many there are (at most :data:`DENSE_TABLE_CELLS`). Memoised on the fields it
    reads (every seed of a config shares one answer).
    """
    return _cells(c.state, c.observation, variant_codes(c)[_BOOTSTRAP_ON_LEAVE], c.integrator,
                  c.alpha, c.beta, c.dt, c.x0, c.v0, c.x_min, c.x_max, tuple(c.voltages))


@lru_cache(maxsize=256)
def _cells(state: str, observation: str, on_leave: int, integrator: str, alpha: float,
           beta: float, dt: float, x0: float, v0: float, x_min: float, x_max: float,
           voltages: tuple[float, ...]) -> tuple[int, int] | None:
    kg = parse_keying(state, observation)
    if kg.use_velocity or on_leave != 0:
        return None
    if kg.kind == "exact":
        if not integer_positions(integrator, alpha, beta, dt, x0, v0, voltages):
            return None
        base, top = math.ceil(x_min), math.floor(x_max)
    else:
        base = state_key(kg.code, False, x_min, 0.0, x_min, kg.width, kg.vwidth)[0]
        top = state_key(kg.code, False, x_max, 0.0, x_min, kg.width, kg.vwidth)[0]
    cells = top - base + 1
    if not 1 <= cells <= DENSE_TABLE_CELLS:
        return None
    return int(base), int(cells)


def dense_args(configs: Sequence[TrainConfig]) -> np.ndarray | None:
    """The kernels' ``dense`` argument of a chunk: ``(n, 2)`` int64 ``base, cells``, or None.

    None (the hash table) unless every run of the chunk has a dense table.
    """
    rows = [dense_cells(c) for c in configs]
    if any(r is None for r in rows):
        return None
    return np.array(rows, dtype=np.int64).reshape(len(rows), 2)

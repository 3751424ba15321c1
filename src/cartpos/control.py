"""Classical controllers: the paper's proportional controller (and room for more).

A controller is a policy ``(x, v, k) -> V`` for :func:`cartpos.rollout.rollout`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cartpos.errors import ParameterError


def _quantize(V: float, clip: float | None, levels: tuple[float, ...] | None) -> float:
    if clip is not None:
        V = min(clip, max(-clip, V))
    if levels is not None:
        arr = np.asarray(levels)
        V = float(arr[int(np.argmin(np.abs(arr - V)))])
    return V


@dataclass(frozen=True)
class PController:
    """Proportional controller ``V = Kp (r - x)`` (the paper's section 4).

    Parameters
    ----------
    kp : float
        Gain in V/m, ``> 0``.
    target : float
        Target position ``r`` in m.
    clip : float, optional
        Saturate ``|V| <= clip`` volts. The paper's controller is unclipped.
    levels : tuple of float, optional
        Round the voltage to the nearest of these (the agent's voltage set); ties go to the
        first.
    """

    kp: float
    target: float = 10.0
    clip: float | None = None
    levels: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.kp) and self.kp > 0):
            raise ParameterError(f"kp must be a finite number > 0 V/m, got {self.kp!r}")
        if self.clip is not None and not (math.isfinite(self.clip) and self.clip > 0):
            raise ParameterError(f"clip must be > 0 V, got {self.clip!r}")

    def __call__(self, x: float, v: float, k: int = 0) -> float:
        """Voltage (V) at position ``x`` (m); ``v`` and ``k`` are unused."""
        return _quantize(self.kp * (self.target - x), self.clip, self.levels)

"""One trajectory of the cart: what a rollout and a greedy validation run produce."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Rollout:
    """One trajectory of the cart.

    Attributes
    ----------
    positions, velocities : numpy.ndarray
        ``n + 1`` values (m, m/s), starting at ``x(0), v(0)``.
    voltages, rewards : numpy.ndarray
        ``n`` values: the voltage applied at each step (V) and the reward it earned.
    terminated : bool
        Whether the cart left the bounds (the last position is outside).
    dt : float
        Step size, in s.
    """

    positions: np.ndarray
    velocities: np.ndarray
    voltages: np.ndarray
    rewards: np.ndarray
    terminated: bool
    dt: float

    def to_dict(self) -> dict:
        """Return the rollout as JSON-ready lists."""
        return {
            "positions": self.positions.tolist(),
            "velocities": self.velocities.tolist(),
            "voltages": self.voltages.tolist(),
            "rewards": self.rewards.tolist(),
            "terminated": bool(self.terminated),
            "dt": self.dt,
        }

"""Trajectory metrics: the paper's three criteria and a few more.

Conventions
-----------
``positions[0]`` is ``x(0)``, and ``positions[k]`` the position after ``k`` steps, at time
``k dt``. All step indices below are indices into ``positions``.

``settle_step``
    The first index from which the cart stays within ``target +- band`` (closed band) to the
    end of the trajectory; ``None`` if the last position is outside the band. The paper counts
    differently for its proportional controller: its "within r +- 1 after 35 time steps" is
    the *last index outside the band*, ``settle_step - 1``, reported as ``settle_step_paper``.
``steady_start``, ``steady_period``
    The steady-state motion: the earliest index ``s`` (then the smallest period ``p <= 10``)
    such that ``|x[i + p] - x[i]| <= 1e-9`` for every ``i >= s`` and the tail from ``s`` holds at
    least two full periods plus one point (``n - s >= 2 p + 1``). ``None`` if there is none, and
    for a trajectory that left the bounds. The paper's "steady-state motion after k steps" is
    this index.
``steady_positions``, ``steady_width``, ``distance_to_target``, ``target_in_range``
    One period of positions from ``steady_start``; their max - min (m); the distance from
    ``target`` to the nearest of them (m); and whether ``target`` lies within their range.
``peak_acceleration``
    ``max |v[k+1] - v[k]| / dt`` over the trajectory, in m/s^2.
``control_effort``
    ``sum V^2 dt``, in V^2 s.
"""

from __future__ import annotations

import math

import numpy as np

from cartpos.errors import ParameterError

STEADY_TOL = 1e-9
"""Tolerance (m) below which two positions count as the same in the steady-state motion."""

MAX_PERIOD = 10
"""Longest period (steps) searched for a steady-state cycle."""


def settle_step(positions, target: float, band: float = 1.0) -> int | None:
    """First index from which every position lies within ``[target - band, target + band]``."""
    x = np.asarray(positions, dtype=float)
    inside = np.abs(x - target) <= band
    if x.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return 0 if outside.size == 0 else int(outside[-1]) + 1


def steady_state(positions, tol: float = STEADY_TOL, max_period: int = MAX_PERIOD):
    """Return ``(start, period)`` of the steady-state cycle, or ``(None, None)``.

    Examples
    --------
    >>> steady_state([0, 2, 10, 8, 10, 8, 10, 8])
    (2, 2)
    >>> steady_state([0, 10, 10, 10, 10])
    (1, 1)
    """
    x = np.asarray(positions, dtype=float)
    n = x.size
    best: tuple[int, int] | None = None
    for p in range(1, max_period + 1):
        if n < 2 * p + 1:
            break
        bad = np.flatnonzero(np.abs(x[p:] - x[:-p]) > tol)
        start = 0 if bad.size == 0 else int(bad[-1]) + 1
        if n - start >= 2 * p + 1 and (best is None or start < best[0]):
            best = (start, p)
    return best if best is not None else (None, None)


TRAJECTORY_KEYS: tuple[str, ...] = (
    "n_steps", "terminated", "settle_step", "settle_time_s", "settle_step_paper", "steady_start",
    "steady_time_s", "steady_period", "steady_positions", "steady_width", "distance_to_target",
    "target_in_range", "total_reward", "peak_acceleration", "control_effort",
)
"""The keys of :func:`trajectory_metrics`, in its order (a stored row holds every one)."""


def trajectory_metrics(
    positions,
    target: float,
    dt: float,
    *,
    voltages=None,
    velocities=None,
    rewards=None,
    band: float = 1.0,
    terminated: bool | None = None,
    x_min: float | None = None,
    x_max: float | None = None,
) -> dict:
    """All metrics of one trajectory, as a JSON-ready dict.

    Parameters
    ----------
    positions : array_like
        ``x(0), x(dt), ...`` in m.
    target : float
        The target ``r`` in m.
    dt : float
        Step size in s (to report times).
    voltages, velocities, rewards : array_like, optional
        Voltages (V), velocities (m/s) and rewards of the steps, for effort, acceleration and
        total reward.
    band : float
        Half-width of the settling band, in m.
    terminated : bool, optional
        Whether the trajectory left the bounds; derived from ``x_min``/``x_max`` if omitted.
    x_min, x_max : float, optional
        Track bounds in m.

    Returns
    -------
    dict
        Keys ``settle_step``, ``settle_time_s``, ``settle_step_paper``, ``steady_start``,
        ``steady_time_s``, ``steady_period``, ``steady_positions``, ``steady_width``,
        ``distance_to_target``, ``target_in_range``, ``total_reward``, ``peak_acceleration``,
        ``control_effort``, ``terminated``, ``n_steps``.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be > 0 s, got {dt!r}")
    if not (math.isfinite(band) and band >= 0):
        raise ParameterError(f"band must be >= 0 m, got {band!r}")
    x = np.asarray(positions, dtype=float)
    x = x[~np.isnan(x)]
    if terminated is None:
        lo = -np.inf if x_min is None else x_min
        hi = np.inf if x_max is None else x_max
        terminated = bool(x.size and (x[-1] < lo or x[-1] > hi))
    out: dict = {"n_steps": int(max(x.size - 1, 0)), "terminated": bool(terminated)}
    s = None if terminated else settle_step(x, target, band)
    out["settle_step"] = s
    out["settle_time_s"] = None if s is None else s * dt
    out["settle_step_paper"] = None if s is None else max(s - 1, 0)
    start, period = (None, None) if terminated else steady_state(x)
    out["steady_start"] = start
    out["steady_time_s"] = None if start is None else start * dt
    out["steady_period"] = period
    if start is None:
        out.update(steady_positions=None, steady_width=None, distance_to_target=None,
                   target_in_range=None)
    else:
        cyc = x[start:start + period]
        out["steady_positions"] = [float(c) for c in cyc]
        out["steady_width"] = float(cyc.max() - cyc.min())
        out["distance_to_target"] = float(np.min(np.abs(cyc - target)))
        out["target_in_range"] = bool(cyc.min() - STEADY_TOL <= target <= cyc.max() + STEADY_TOL)
    if rewards is not None:
        rw = np.asarray(rewards, dtype=float)
        out["total_reward"] = float(np.nansum(rw))
    else:
        out["total_reward"] = None
    if velocities is not None:
        vel = np.asarray(velocities, dtype=float)
        vel = vel[~np.isnan(vel)]
        out["peak_acceleration"] = (
            float(np.max(np.abs(np.diff(vel))) / dt) if vel.size > 1 else 0.0
        )
    else:
        out["peak_acceleration"] = None
    if voltages is not None:
        u = np.asarray(voltages, dtype=float)
        out["control_effort"] = float(np.nansum(u * u) * dt)
    else:
        out["control_effort"] = None
    return out


def rollout_metrics(ro, target: float, band: float = 1.0) -> dict:
    """:func:`trajectory_metrics` of a :class:`~cartpos.learn.qlearning.Rollout`."""
    return trajectory_metrics(
        ro.positions, target, ro.dt, voltages=ro.voltages, velocities=ro.velocities,
        rewards=ro.rewards, band=band, terminated=ro.terminated,
    )


def converged_after(curve, window: int = 5, tol: float = 0.0) -> int | None:
    """Number of samples after which a learning curve stays at its final value.

    The smallest 1-based sample ``k`` such that every later sample's value is within ``tol``
    (absolute) of the last value, checked over the whole remaining curve; a curve must end
    with at least ``window`` samples at that level. ``None`` if it never settles.
    """
    c = np.asarray(curve, dtype=float)
    if c.size == 0:
        return None
    off = np.flatnonzero(np.abs(c - c[-1]) > tol)
    k = 0 if off.size == 0 else int(off[-1]) + 1
    return k if c.size - k >= window else None

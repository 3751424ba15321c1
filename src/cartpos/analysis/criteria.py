"""What one run scores: the one registry of criteria, with names that say which quantity.

Every table, figure, claim and report takes a criterion's label, unit and direction from
:data:`CRITERIA` (look one up with :func:`get`). A criterion's name says which quantity it is:
"distance to r" alone is ambiguous (the steady cycle's *minimum* distance, its *mean* distance
and the *final* distance are three different numbers), so no criterion is called that.

Each :class:`Criterion` has

- ``score(rollout, target)``: the value of one trajectory (a
  :class:`cartpos.learn.trajectory.Rollout`; target ``r`` in m), NaN where undefined (for example no
  steady state); ``None`` for a quantity of the training run rather than of a trajectory;
- ``metric``: the key under which :mod:`cartpos.study.measure` (and
  :func:`cartpos.analysis.metrics.rollout_metrics`) already stores the same value in a run's row, so
  reports read stored runs without recomputing (a test checks ``score`` against it);
- ``undefined``: what a run scores where the quantity is undefined, for ranking: ``"horizon"``
  (a time: the rollout's horizon, never reached), ``"worst"`` (ranks below every defined
  value) or ``"nan"`` (left out).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cartpos.analysis.metrics import settle_step, steady_state
from cartpos.errors import ParameterError


@dataclass(frozen=True)
class Criterion:
    """One per-run quantity: its name, words, unit, direction and how a trajectory scores it.

    Attributes
    ----------
    name : str
        Registry key (says which quantity: ``cycle_mean_distance``, not ``distance``).
    label : str
        Words for tables and axes, without the unit.
    unit : str
        ``"s"``, ``"m"``, ``"time steps"``, ``"reward"`` (the run's own reward units), ``""``.
    lower_is_better : bool
    metric : str
        Key of the same value in a run's stored metrics.
    score : callable or None
        ``score(rollout, target) -> float`` (NaN: undefined); None for a training quantity.
    undefined : {"horizon", "worst", "nan"}
        How an undefined value counts when runs are ranked.
    doc : str
        One sentence: the definition.
    """

    name: str
    label: str
    unit: str
    lower_is_better: bool
    metric: str
    score: Callable | None
    undefined: str
    doc: str

    def axis_label(self) -> str:
        """``label (unit)``, or the label alone for a unitless quantity."""
        return f"{self.label} ({self.unit})" if self.unit else self.label

    @property
    def better(self) -> str:
        """``"lower"`` or ``"higher"``."""
        return "lower" if self.lower_is_better else "higher"


def _positions(ro) -> np.ndarray:
    x = np.asarray(ro.positions, dtype=float)
    return x[~np.isnan(x)]


def _cycle(ro):
    if ro.terminated:
        return None
    x = _positions(ro)
    start, period = steady_state(x)
    return None if start is None else (start, x[start:start + period])


def _steady_start(ro, target: float) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else float(c[0])


def _steady_time(ro, target: float) -> float:
    return _steady_start(ro, target) * float(ro.dt)


def _steady_width(ro, target: float) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else float(c[1].max() - c[1].min())


def _cycle_min(ro, target: float) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else float(np.min(np.abs(c[1] - target)))


def _cycle_mean(ro, target: float) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else float(np.mean(np.abs(c[1] - target)))


def _final_distance(ro, target: float) -> float:
    x = _positions(ro)
    return float(abs(x[-1] - target)) if x.size else float("nan")


def _settle_step(ro, target: float) -> float:
    s = None if ro.terminated else settle_step(_positions(ro), target, 1.0)
    return float("nan") if s is None else float(s)


def _settle_time(ro, target: float) -> float:
    return _settle_step(ro, target) * float(ro.dt)


def _total_reward(ro, target: float) -> float:
    return float(np.nansum(np.asarray(ro.rewards, dtype=float)))


def _control_effort(ro, target: float) -> float:
    u = np.asarray(ro.voltages, dtype=float)
    return float(np.nansum(u * u) * float(ro.dt))


_ALL: tuple[Criterion, ...] = (
    Criterion("steady_time", "time to steady state", "s", True, "steady_time_s",
              _steady_time, "horizon",
              "Time from which the positions repeat with a period of at most 10 steps "
              "(cartpos.analysis.metrics.steady_state); a run without one counts as the horizon."),
    Criterion("steady_start", "steps to steady state", "time steps", True, "steady_start",
              _steady_start, "horizon",
              "The same in steps: the first index from which the positions repeat."),
    Criterion("steady_width", "steady-cycle width", "m", True, "steady_width",
              _steady_width, "worst",
              "Largest minus smallest position of one period of the steady cycle."),
    Criterion("cycle_mean_distance", "steady cycle's mean distance to r", "m", True,
              "mean_distance", _cycle_mean, "worst",
              "Mean of |x - r| over one period of the steady cycle (the paper's "
              "'closest to r')."),
    Criterion("cycle_min_distance", "steady cycle's smallest distance to r", "m", True,
              "distance_to_target", _cycle_min, "worst",
              "Smallest |x - r| over one period of the steady cycle."),
    Criterion("final_distance", "final distance to r", "m", True, "final_distance",
              _final_distance, "worst", "|x - r| at the last step of the rollout."),
    Criterion("settle_step", "settle step, from which the cart stays in the band",
              "time steps", True, "settle_step", _settle_step, "horizon",
              "First index from which the cart stays within the band r ± 1 m to the end."),
    Criterion("settle_time", "time from which the cart stays in the band", "s", True,
              "settle_time_s", _settle_time, "horizon",
              "The same in seconds."),
    Criterion("total_reward", "greedy total reward", "reward", False, "total_reward",
              _total_reward, "worst",
              "Sum of the rewards of the greedy (epsilon 0) rollout, in the run's reward."),
    Criterion("control_effort", "control effort", "V² s", True, "control_effort",
              _control_effort, "worst", "Sum of V² dt over the rollout."),
    Criterion("final_reward", "final reward (mean round total, last sample)", "reward",
              False, "final_reward", None, "worst",
              "Mean total reward per round of the last training sample (the learning "
              "curve's last point)."),
)

CRITERIA: dict[str, Criterion] = {c.name: c for c in _ALL}
"""Every criterion by name."""

PAPER_CRITERIA: tuple[str, ...] = ("steady_time", "steady_width", "cycle_mean_distance")
"""The paper's three comparison criteria (earliest steady state, smallest width, closest)."""

BY_METRIC: dict[str, Criterion] = {c.metric: c for c in _ALL}
"""Every criterion by the key of its stored metric."""


def get(name: str) -> Criterion:
    """The criterion ``name`` (or the one stored under the metric key ``name``).

    Raises
    ------
    ParameterError
        For an unknown name, listing the known ones.
    """
    c = CRITERIA.get(name) or BY_METRIC.get(name)
    if c is None:
        raise ParameterError(f"unknown criterion {name!r}; known: {', '.join(CRITERIA)}")
    return c


def label(name: str) -> str:
    """``label (unit)`` of a criterion (by name or metric key)."""
    return get(name).axis_label()


def for_ranking(values, name: str, horizon: float | None = None) -> np.ndarray:
    """Per-run values with undefined ones (NaN) replaced as the criterion says.

    ``"horizon"``: by ``horizon`` (the rollout's length in the criterion's unit; required);
    ``"worst"``: by ``+inf`` (lower is better) or ``-inf``; ``"nan"``: kept NaN.
    """
    c = get(name)
    v = np.asarray(values, dtype=float)
    if c.undefined == "horizon":
        if horizon is None:
            raise ParameterError(f"criterion {c.name!r} needs the horizon for undefined runs")
        return np.where(np.isnan(v), float(horizon), v)
    if c.undefined == "worst":
        return np.where(np.isnan(v), np.inf if c.lower_is_better else -np.inf, v)
    return v


__all__ = ["BY_METRIC", "CRITERIA", "PAPER_CRITERIA", "Criterion", "for_ranking", "get",
           "label"]

"""What one run scores: the one registry of criteria, with names that say which quantity.

Every table, figure, claim and report takes a criterion's label, unit and direction from
:data:`CRITERIA` (look one up with :func:`get`). A criterion's name says which quantity it is:
"distance to r" alone is ambiguous (the steady cycle's *minimum* distance, its *mean* distance
and the *final* distance are three different numbers), so no criterion is called that.

Each :class:`Criterion` has

- ``score(rollout, task)``: the value of one trajectory (a
  :class:`cartpos.learn.trajectory.Rollout`; ``task`` a :class:`Task`: the target ``r`` in m, the
  band, the horizon and the track), NaN where undefined (for example no steady state);
  ``None`` for a quantity of the training run rather than of a trajectory;
- ``metric``: the key under which :mod:`cartpos.study.measure` (and
  :func:`cartpos.analysis.metrics.rollout_metrics`) already stores the same value in a run's row, so
  reports read stored runs without recomputing (a test checks ``score`` against it);
- ``undefined``: what a run scores where the quantity is undefined, for ranking:
  ``"censored"`` (a time that did not happen within the horizon: never a number; a report
  gives the share of runs where it happens and its median among them,
  :func:`censored_summary`), ``"worst"`` (ranks below every defined value) or ``"nan"``
  (left out);
- ``task``: True for the *task criteria*, defined by the task itself (bring the cart to ``r``
  and keep it within ``r ± band``) and by no arm's reward, so every run of every arm has them
  (:data:`TASK_CRITERIA`); :func:`task_metrics` computes them for a run's stored row.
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
        ``score(rollout, task) -> float`` (NaN: undefined); None for a training quantity.
    undefined : {"censored", "worst", "nan"}
        How an undefined value counts when runs are ranked (``"censored"``: not at all).
    doc : str
        One sentence: the definition.
    task : bool
        Whether it is a task criterion (every run has it; no arm's reward enters it).
    """

    name: str
    label: str
    unit: str
    lower_is_better: bool
    metric: str
    score: Callable | None
    undefined: str
    doc: str
    task: bool = False

    def axis_label(self) -> str:
        """``label (unit)``, or the label alone for a unitless quantity."""
        return f"{self.label} ({self.unit})" if self.unit else self.label

    @property
    def better(self) -> str:
        """``"lower"`` or ``"higher"``."""
        return "lower" if self.lower_is_better else "higher"


DEFAULT_BAND = 1.0
"""Half-width (m) of the task's band ``r ± band``: the paper's (its controllers are judged by
"within r ± 1")."""

DEFAULT_HOLD = 10
"""Steps at the end of the horizon the cart must spend inside the band for a success (the last
10 of the paper's 50: 2 s at ``dt = 0.2`` s)."""


@dataclass(frozen=True)
class Task:
    """What the task asks of one rollout, and what it is judged against.

    Attributes
    ----------
    target : float
        ``r``, in m.
    band : float
        Half-width of the band ``r ± band``, in m (> 0).
    hold : int
        Last steps of the horizon a success spends inside the band (``1 <= hold <= steps``).
    steps : int
        The horizon, in steps (a rollout that leaves the track ends earlier).
    x_min, x_max : float
        The track, in m.
    """

    target: float = 10.0
    band: float = DEFAULT_BAND
    hold: int = DEFAULT_HOLD
    steps: int = 50
    x_min: float = -10.0
    x_max: float = 20.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.band) and self.band > 0):
            raise ParameterError(f"band must be a finite number > 0 m, got {self.band!r}")
        if isinstance(self.hold, bool) or int(self.hold) != self.hold or self.hold < 1:
            raise ParameterError(f"hold must be an integer >= 1 step, got {self.hold!r}")
        if self.hold > self.steps:
            raise ParameterError(f"hold {self.hold!r} exceeds the horizon of {self.steps} "
                                 "steps")

    @classmethod
    def of(cls, config, band: float = DEFAULT_BAND, hold: int = DEFAULT_HOLD) -> Task:
        """The task of a run config (with ``target``, ``steps``, ``x_min``, ``x_max``)."""
        return cls(float(config.target), float(band), int(hold), int(config.steps),
                   float(config.x_min), float(config.x_max))

    @property
    def worst_distance(self) -> float:
        """The farthest a point of the track lies from ``r`` (m).

        What a step after leaving the track counts as distance.
        """
        return float(max(self.target - self.x_min, self.x_max - self.target))


def _positions(ro) -> np.ndarray:
    x = np.asarray(ro.positions, dtype=float)
    return x[~np.isnan(x)]


def _cycle(ro):
    if ro.terminated:
        return None
    x = _positions(ro)
    start, period = steady_state(x)
    return None if start is None else (start, x[start:start + period])


def _steady_start(ro, task: Task) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else float(c[0])


def _steady_time(ro, task: Task) -> float:
    return _steady_start(ro, task) * float(ro.dt)


def _steady_width(ro, task: Task) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else float(c[1].max() - c[1].min())


def _cycle_min(ro, task: Task) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else float(np.min(np.abs(c[1] - task.target)))


def _cycle_mean(ro, task: Task) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else float(np.mean(np.abs(c[1] - task.target)))


def _final_distance(ro, task: Task) -> float:
    x = _positions(ro)
    return float(abs(x[-1] - task.target)) if x.size else float("nan")


def _settle_step(ro, task: Task) -> float:
    s = None if ro.terminated else settle_step(_positions(ro), task.target, task.band)
    return float("nan") if s is None else float(s)


def _settle_time(ro, task: Task) -> float:
    return _settle_step(ro, task) * float(ro.dt)


def _total_reward(ro, task: Task) -> float:
    return float(np.nansum(np.asarray(ro.rewards, dtype=float)))


def _control_effort(ro, task: Task) -> float:
    u = np.asarray(ro.voltages, dtype=float)
    return float(np.nansum(u * u) * float(ro.dt))


# ---------------------------------------------------------------------- task criteria
def _horizon(ro, task: Task) -> tuple[np.ndarray, np.ndarray, int | None]:
    """Distances, in-band flags and the leaving step over the horizon's steps ``k = 1..steps``.

    ``|x_k - r|`` (the worst distance from the step that leaves the track on), whether ``x_k``
    lies in the band on the track, and the step at which the cart left (``None``: it did not).
    """
    x = _positions(ro)[1:task.steps + 1]
    outside = np.flatnonzero((x < task.x_min) | (x > task.x_max))
    alive = int(outside[0]) if outside.size else x.size  # steps 1..alive lie on the track
    d = np.full(task.steps, task.worst_distance)
    d[:alive] = np.abs(x[:alive] - task.target)
    inside = np.zeros(task.steps, dtype=bool)
    inside[:alive] = d[:alive] <= task.band
    return d, inside, (alive + 1 if outside.size else None)


def _success(ro, task: Task) -> float:
    return float(bool(np.all(_horizon(ro, task)[1][task.steps - task.hold:])))


def _band_share(ro, task: Task) -> float:
    return float(np.mean(_horizon(ro, task)[1]))


def _task_distance(ro, task: Task) -> float:
    return float(np.mean(_horizon(ro, task)[0]))


def _leaves(ro, task: Task) -> float:
    return float(_horizon(ro, task)[2] is not None)


def _leave_step(ro, task: Task) -> float:
    left = _horizon(ro, task)[2]
    return float("nan") if left is None else float(left)


def _entry_step(ro, task: Task) -> float:
    left = _horizon(ro, task)[2]
    x = _positions(ro)[:task.steps + 1 if left is None else left]
    hit = np.flatnonzero(np.abs(x - task.target) <= task.band)
    return float(hit[0]) if hit.size else float("nan")


_ALL: tuple[Criterion, ...] = (
    Criterion("steady_time", "time to steady state", "s", True, "steady_time_s",
              _steady_time, "censored",
              "Time from which the positions repeat with a period of at most 10 steps "
              "(cartpos.analysis.metrics.steady_state); a run without one has none (censored)."),
    Criterion("steady_start", "steps to steady state", "time steps", True, "steady_start",
              _steady_start, "censored",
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
              "time steps", True, "settle_step", _settle_step, "censored",
              "First index from which the cart stays within the band r ± band to the end."),
    Criterion("settle_time", "time from which the cart stays in the band", "s", True,
              "settle_time_s", _settle_time, "censored",
              "The same in seconds."),
    Criterion("total_reward", "greedy total reward", "reward", False, "total_reward",
              _total_reward, "worst",
              "Sum of the rewards of the greedy (epsilon 0) rollout, in the run's reward."),
    Criterion("control_effort", "control effort", "V² s", True, "control_effort",
              _control_effort, "worst",
              "Sum of V² dt over the rollout (up to the step that leaves the track).",
              task=True),
    Criterion("final_reward", "final reward (mean round total, last sample)", "reward",
              False, "final_reward", None, "worst",
              "Mean total reward per round of the last training sample (the learning "
              "curve's last point)."),
    Criterion("success", "success (in the band for the last steps)", "", False,
              "task_success", _success, "worst",
              "1 if the greedy rollout stays on the track and lies within r ± band at each of "
              "the last hold steps of the horizon, else 0 (a share over runs).", task=True),
    Criterion("band_share", "share of the horizon inside the band", "", False,
              "task_band_share", _band_share, "worst",
              "Share of the horizon's steps 1..steps after which the cart lies within r ± band "
              "(steps after leaving the track count as outside).", task=True),
    Criterion("task_distance", "mean distance to r over the horizon", "m", True,
              "task_mean_distance", _task_distance, "worst",
              "Mean of |x_k - r| over the steps k = 1..steps of the horizon, every step from "
              "the one that leaves the track on counted at the worst distance of the track "
              "from r (20 m on the paper's track).", task=True),
    Criterion("leaves", "leaves the track", "", True, "task_leaves", _leaves, "worst",
              "1 if the greedy rollout leaves the track within the horizon, else 0 (a share "
              "over runs).", task=True),
    Criterion("leave_step", "step at which the cart leaves the track", "time steps", False,
              "task_leave_step", _leave_step, "censored",
              "Index of the first position outside the track; none (censored) for a rollout "
              "that stays on it.", task=True),
    Criterion("entry_step", "step at which the cart first enters the band", "time steps",
              True, "task_entry_step", _entry_step, "censored",
              "First index at which the cart lies within r ± band (before leaving the track); "
              "none (censored) if it never does.", task=True),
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


def for_ranking(values, name: str) -> np.ndarray:
    """Per-run values with undefined ones (NaN) replaced as the criterion says.

    ``"worst"``: by ``+inf`` (lower is better) or ``-inf``; ``"nan"``: kept NaN.

    Raises
    ------
    ParameterError
        For a ``"censored"`` time: a time that did not happen is no number to rank by
        (:func:`censored_summary` reports it).
    """
    c = get(name)
    v = np.asarray(values, dtype=float)
    if c.undefined == "censored":
        raise ParameterError(f"criterion {c.name!r} is a time that may not happen; report "
                             "the share of runs where it happens and its median among them "
                             "(criteria.censored_summary), never a number for the others")
    if c.undefined == "worst":
        return np.where(np.isnan(v), np.inf if c.lower_is_better else -np.inf, v)
    return v


def censored_summary(values) -> dict:
    """A time that may not happen: how many runs have it, and its median among them.

    Parameters
    ----------
    values : array_like
        Per-run values, NaN where the time did not happen within the horizon.

    Returns
    -------
    dict
        ``runs`` (all), ``happened`` (runs with a value), ``share`` (``happened / runs``;
        ``None`` for no runs) and ``median`` (among the runs with a value; ``None`` if none
        has one). The runs without one never enter the median.

    Examples
    --------
    >>> censored_summary([2.0, float("nan"), 4.0, float("nan")])
    {'runs': 4, 'happened': 2, 'share': 0.5, 'median': 3.0}
    """
    v = np.asarray(values, dtype=float).ravel()
    have = v[~np.isnan(v)]
    return {"runs": int(v.size), "happened": int(have.size),
            "share": float(have.size / v.size) if v.size else None,
            "median": float(np.median(have)) if have.size else None}


TASK_CRITERIA: tuple[str, ...] = tuple(c.name for c in _ALL if c.task)
"""The task criteria, in table order: defined by the task, so every run has them."""


def task_metrics(ro, task: Task) -> dict[str, float | None]:
    """Every task criterion of one rollout, by its metric key (``None``: did not happen).

    What :mod:`cartpos.study.measure` stores in a run's row, and what a reference policy's
    rollout scores: the one computation of the task criteria.
    """
    out: dict[str, float | None] = {}
    for name in TASK_CRITERIA:
        c = CRITERIA[name]
        v = c.score(ro, task)
        out[c.metric] = None if np.isnan(v) else v
    return out


__all__ = ["BY_METRIC", "CRITERIA", "DEFAULT_BAND", "DEFAULT_HOLD", "PAPER_CRITERIA",
           "TASK_CRITERIA", "Criterion", "Task", "censored_summary", "for_ranking", "get",
           "label", "task_metrics"]

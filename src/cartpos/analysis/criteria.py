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

The quantities reports compute from a cell's stored values rather than from a trajectory are
registry entries too (:data:`DERIVED`, each a :class:`Derived` with its pure function over
per-run arrays): :func:`has_steady`, :func:`optimality_gap` and :func:`at_optimum`; every
normalized score is :func:`normalized_score`.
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
    over_runs : callable or None
        ``over_runs(horizon, task) -> ndarray``: the same value for every run of a
        :class:`Horizon` at once (``score`` is it on one run); None where the criterion has
        no array form.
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
    over_runs: Callable | None = None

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


def cycle_mean_distance(cycle, target: float) -> float:
    """Mean ``|x - r|`` (m) over one period ``cycle`` of the steady positions (m).

    The one computation of the ``cycle_mean_distance`` criterion, for a rollout
    (its ``score``) and for the steady positions a run's row already holds.
    """
    return float(np.mean(np.abs(np.asarray(cycle, dtype=float) - target)))


def _cycle_mean(ro, task: Task) -> float:
    c = _cycle(ro)
    return float("nan") if c is None else cycle_mean_distance(c[1], task.target)


def final_distance(positions, target: float) -> float:
    """``|x_end - r|`` (m): the distance to ``target`` (m) of the last position (m).

    The one computation of the ``final_distance`` criterion, for a rollout (its ``score``)
    and for positions a caller holds (a cart map's rollouts, a deep run's greedy rollout).
    NaN padding (a rollout that left the track early) is skipped; NaN for no positions.

    Examples
    --------
    >>> final_distance([0.0, 4.0, 9.5, float("nan")], 10.0)
    0.5
    """
    x = np.asarray(positions, dtype=float)
    x = x[~np.isnan(x)]
    return float(abs(x[-1] - target)) if x.size else float("nan")


def _final_distance(ro, task: Task) -> float:
    return final_distance(ro.positions, task.target)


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
@dataclass(frozen=True, eq=False)
class Trajectories:
    """The greedy positions of many runs, one row each, for the task criteria over arrays.

    Attributes
    ----------
    positions : numpy.ndarray
        ``(n, T)`` positions in m, row ``i`` run ``i``'s ``x(0), x(dt), ...`` followed by NaN
        padding (a rollout that leaves the track ends early).

    The task criteria of a chunk's runs are computed on it at once (:func:`task_scores`);
    one rollout is a one-row :class:`Trajectories` (:meth:`of`), so a single run and a chunk
    take the very same arithmetic.
    """

    positions: np.ndarray

    @classmethod
    def of(cls, rollouts) -> Trajectories:
        """The positions of ``rollouts`` (each with ``positions``), NaN padded to one width."""
        rows = [_positions(ro) for ro in rollouts]
        width = max((r.size for r in rows), default=0)
        x = np.full((len(rows), width), np.nan)
        for i, r in enumerate(rows):
            x[i, :r.size] = r
        return cls(x)

    def __len__(self) -> int:
        return int(self.positions.shape[0])


@dataclass(frozen=True)
class Horizon:
    """What the task criteria read of runs over the horizon's steps ``k = 1..steps``.

    Attributes
    ----------
    distance : numpy.ndarray
        ``(n, steps)`` ``|x_k - r|`` in m, the worst distance from the step that leaves the
        track on (:attr:`Task.worst_distance`).
    inside : numpy.ndarray
        ``(n, steps)`` whether ``x_k`` lies in the band on the track.
    left : numpy.ndarray
        ``(n,)`` the step at which each cart left the track, ``-1`` where it did not.
    entry : numpy.ndarray
        ``(n,)`` the first index at which the cart lies within ``r ± band`` before leaving
        the track, ``-1`` where it never does.
    """

    distance: np.ndarray
    inside: np.ndarray
    left: np.ndarray
    entry: np.ndarray


def horizon(traj: Trajectories, task: Task) -> Horizon:
    """The :class:`Horizon` of every run of ``traj`` under ``task`` (numpy over the runs)."""
    n, steps = len(traj), task.steps
    x = np.full((n, steps + 1), np.nan)
    width = min(traj.positions.shape[1], steps + 1)
    x[:, :width] = traj.positions[:, :width]
    xs = x[:, 1:]
    off = (xs < task.x_min) | (xs > task.x_max)  # NaN padding is on no side
    gone = off.any(axis=1)
    alive = np.where(gone, np.argmax(off, axis=1), np.count_nonzero(~np.isnan(xs), axis=1))
    on = np.arange(steps)[None, :] < alive[:, None]  # steps 1..alive lie on the track
    d = np.where(on, np.abs(xs - task.target), task.worst_distance)
    left = np.where(gone, alive + 1, -1)
    upto = np.where(gone, left, steps + 1)  # positions before leaving (the horizon's)
    near = (np.arange(steps + 1)[None, :] < upto[:, None]) & (np.abs(x - task.target)
                                                              <= task.band)
    entry = np.where(near.any(axis=1), np.argmax(near, axis=1), -1)
    return Horizon(d, on & (d <= task.band), left, entry)


def _count(index: np.ndarray) -> np.ndarray:
    """Step indices as floats, NaN where ``-1`` (did not happen)."""
    return np.where(index >= 0, index.astype(float), np.nan)


def _success(h: Horizon, task: Task) -> np.ndarray:
    return np.all(h.inside[:, task.steps - task.hold:], axis=1).astype(float)


def _band_share(h: Horizon, task: Task) -> np.ndarray:
    return np.mean(h.inside, axis=1)


def _task_distance(h: Horizon, task: Task) -> np.ndarray:
    return np.mean(h.distance, axis=1)


def _leaves(h: Horizon, task: Task) -> np.ndarray:
    return (h.left >= 0).astype(float)


def _leave_step(h: Horizon, task: Task) -> np.ndarray:
    return _count(h.left)


def _entry_step(h: Horizon, task: Task) -> np.ndarray:
    return _count(h.entry)


def _one(over_runs: Callable) -> Callable:
    """A task criterion of one rollout: its array form on a one-row :class:`Trajectories`."""

    def score(ro, task: Task) -> float:
        return float(over_runs(horizon(Trajectories.of([ro]), task), task)[0])

    score.__doc__ = f"{over_runs.__name__} of one rollout."
    return score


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
              "task_success", _one(_success), "worst",
              "1 if the greedy rollout stays on the track and lies within r ± band at each of "
              "the last hold steps of the horizon, else 0 (a share over runs).", task=True,
              over_runs=_success),
    Criterion("band_share", "share of the horizon inside the band", "", False,
              "task_band_share", _one(_band_share), "worst",
              "Share of the horizon's steps 1..steps after which the cart lies within r ± band "
              "(steps after leaving the track count as outside).", task=True,
              over_runs=_band_share),
    Criterion("task_distance", "mean distance to r over the horizon", "m", True,
              "task_mean_distance", _one(_task_distance), "worst",
              "Mean of |x_k - r| over the steps k = 1..steps of the horizon, every step from "
              "the one that leaves the track on counted at the worst distance of the track "
              "from r (20 m on the paper's track).", task=True,
              over_runs=_task_distance),
    Criterion("leaves", "leaves the track", "", True, "task_leaves", _one(_leaves),
              "worst",
              "1 if the greedy rollout leaves the track within the horizon, else 0 (a share "
              "over runs).", task=True,
              over_runs=_leaves),
    Criterion("leave_step", "step at which the cart leaves the track", "time steps", False,
              "task_leave_step", _one(_leave_step), "censored",
              "Index of the first position outside the track; none (censored) for a rollout "
              "that stays on it.", task=True,
              over_runs=_leave_step),
    Criterion("entry_step", "step at which the cart first enters the band", "time steps",
              True, "task_entry_step", _one(_entry_step), "censored",
              "First index at which the cart lies within r ± band (before leaving the track); "
              "none (censored) if it never does.", task=True,
              over_runs=_entry_step),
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


# ---------------------------------------------------------------------- over a cell's runs
OPTIMUM_TOL = 1e-9
"""A run whose optimality gap is at most this is at the optimum (reward units)."""


def has_steady(steady_start) -> np.ndarray:
    """1.0 for each run with a steady state (a stored ``steady_start``), 0.0 without (NaN).

    Examples
    --------
    >>> has_steady([3.0, float("nan")]).tolist()
    [1.0, 0.0]
    """
    return (~np.isnan(np.asarray(steady_start, dtype=float))).astype(float)


def optimality_gap(total, optimum: float | None) -> np.ndarray:
    """``optimum - total`` per run (reward units): how far each greedy return is below the best.

    NaN for every run when the cell's optimum is unknown (``None``).

    Examples
    --------
    >>> optimality_gap([8.0, 10.0], 10.0).tolist()
    [2.0, 0.0]
    """
    t = np.asarray(total, dtype=float)
    return np.full(t.shape, np.nan) if optimum is None else optimum - t


def at_optimum(gap, tol: float = OPTIMUM_TOL) -> np.ndarray:
    """1.0 for each run whose :func:`optimality_gap` is at most ``tol``, 0.0 above, NaN unknown.

    Examples
    --------
    >>> at_optimum([0.0, 2.0, float("nan")]).tolist()
    [1.0, 0.0, nan]
    """
    g = np.asarray(gap, dtype=float)
    return np.where(np.isnan(g), np.nan, (g <= tol).astype(float))


def normalized_score(values, low: float | None, best: float | None) -> np.ndarray:
    """``(values - low) / (best - low)``: 0 at ``low`` (the random policy), 1 at ``best``.

    The one normalization of every normalized score (a reward against the cell's optimum, a
    task criterion against its best reference); NaN for every run when either end is
    unknown (``None``: the caller found no usable normalization).

    Examples
    --------
    >>> normalized_score([0.0, 5.0, 10.0], 0.0, 10.0).tolist()
    [0.0, 0.5, 1.0]
    """
    v = np.asarray(values, dtype=float)
    if low is None or best is None:
        return np.full(v.shape, np.nan)
    return (v - low) / (best - low)


@dataclass(frozen=True)
class Derived:
    """A per-run quantity a report shows that is computed from a run's stored values.

    Attributes
    ----------
    name : str
        Registry key (the report's column).
    label : str
        Words for tables and axes, without the unit.
    unit : str
        As :attr:`Criterion.unit`.
    lower_is_better : bool
    stat : {"median", "mean"}
        The statistic a report gives over runs (``"mean"``: a share of 0/1 values).
    compute : callable
        The pure function over arrays of per-run values that computes it.
    doc : str
        One sentence: the definition.
    """

    name: str
    label: str
    unit: str
    lower_is_better: bool
    stat: str
    compute: Callable
    doc: str


DERIVED: dict[str, Derived] = {d.name: d for d in (
    Derived("has_steady", "share with a steady state", "", False, "mean", has_steady,
            "1 if the greedy rollout reaches a steady state (steady_start is defined), else "
            "0 (a share over runs)."),
    Derived("gap", "optimality gap", "reward", True, "median", optimality_gap,
            "The cell's best greedy total (cartpos.control.optimal) minus the run's."),
    Derived("at_optimum", "share at the optimum", "", False, "mean", at_optimum,
            "1 if the run's optimality gap is at most OPTIMUM_TOL, else 0 (a share over "
            "runs)."),
)}
"""The quantities reports compute from stored values (over a cell's runs), by name."""


def normalized_label(name: str) -> str:
    """Words for the normalized score of the criterion ``name`` (unitless, higher is better)."""
    return f"{get(name).label}, normalized"


TASK_CRITERIA: tuple[str, ...] = tuple(c.name for c in _ALL if c.task)
"""The task criteria, in table order: defined by the task, so every run has them."""


def task_metrics(ro, task: Task) -> dict[str, float | None]:
    """Every task criterion of one rollout, by its metric key (``None``: did not happen).

    What a reference policy's rollout scores: :func:`task_metrics_many` of one rollout.
    """
    return task_metrics_many([ro], task)[0]


def task_metrics_many(rollouts, task: Task) -> list[dict[str, float | None]]:
    """Every task criterion of each of ``rollouts``, by its metric key (``None``: did not happen).

    What :mod:`cartpos.study.measure` stores in the rows of a chunk's runs: the one
    computation of the task criteria. The criteria with an array form
    (:attr:`Criterion.over_runs`) are computed for all the rollouts at once, on one
    :func:`horizon`; the others rollout by rollout (their ``score``).
    """
    rollouts = list(rollouts)
    h = horizon(Trajectories.of(rollouts), task)
    columns: dict[str, list] = {}
    for name in TASK_CRITERIA:
        c = CRITERIA[name]
        v = (c.over_runs(h, task).tolist() if c.over_runs is not None
             else [c.score(ro, task) for ro in rollouts])
        columns[c.metric] = [None if x != x else x for x in v]  # NaN: did not happen
    return [dict(zip(columns, values, strict=True)) for values in zip(*columns.values(),
                                                                       strict=True)]


__all__ = ["BY_METRIC", "CRITERIA", "DEFAULT_BAND", "DEFAULT_HOLD", "DERIVED", "OPTIMUM_TOL",
           "PAPER_CRITERIA", "TASK_CRITERIA", "Criterion", "Derived", "Horizon", "Task",
           "Trajectories", "at_optimum", "censored_summary", "cycle_mean_distance",
           "final_distance", "for_ranking", "get", "has_steady", "horizon", "label",
           "normalized_label", "normalized_score", "optimality_gap", "task_metrics",
           "task_metrics_many"]

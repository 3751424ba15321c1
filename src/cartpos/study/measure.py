"""What the runner keeps of each run: summary metrics and compact arrays, as a store row.

Everything a report needs is computed here, once per run, from the training result alone, so
reports, exports and the paper's claims are computed from store rows without training again.

Metrics (JSON; ``None`` where undefined; times in s, positions in m)
--------------------------------------------------------------------
``final_reward``
    Mean round total of the last sample (the learning curve's last point).
``converged_after``
    :func:`cartpos.analysis.metrics.converged_after` of the learning curve (``None``: never).
``total_steps``, ``n_states``
    Agent steps of training; rows of the final Q-table.
``eps_zero_sample``
    The 1-based sample in which epsilon reached 0 (``None``: never).
greedy rollout (epsilon 0, no learning, on the training cart)
    every key of :func:`cartpos.analysis.metrics.rollout_metrics` (``settle_step``,
    ``steady_start``, ``steady_period``, ``steady_positions``, ``steady_width``,
    ``distance_to_target``, ``target_in_range``, ``total_reward``, ``peak_acceleration``,
    ``control_effort``, ``terminated``, ...), plus ``mean_distance`` (mean ``|x - r|`` over one
    period of the steady cycle: the registry's
    :func:`~cartpos.analysis.criteria.cycle_mean_distance`), ``cycle_voltages`` (the voltages
    of that period), ``v1`` (velocity after the first step, m/s) and ``a1``
    (``(v1 - v0) / dt``, m/s^2).
shaped runs only (a config with a ``potential``; unshaped rows are unchanged)
    ``final_reward``, ``total_reward`` and the greedy rewards are always the *base* reward's
    (the config's ``reward``), so a report's optimum, optimality gap and normalization compare
    shaped and unshaped arms on the task's own reward. A shaped row adds
    ``shaped_total_reward`` (the greedy rollout's undiscounted total of the shaped rewards
    the agent learnt from), ``potential_start`` (``Phi(s_0)``) and ``potential_end``
    (``Phi(s_T)``, 0 if the rollout left the track); the potential itself is in the row's
    config.
task criteria (:data:`cartpos.analysis.criteria.TASK_CRITERIA`, computed by the registry's
:func:`cartpos.analysis.criteria.task_metrics_many` from the greedy rollouts of a chunk's
runs at once, the band and the hold)
    ``task_success``, ``task_band_share``, ``task_mean_distance``, ``task_leaves``,
    ``task_leave_step`` and ``task_entry_step`` (``None``: the cart never leaves, never
    enters the band); every run has them, whatever its reward. Rows carry them since
    :data:`~cartpos.study.store.MEASURE_VERSION` 2 (the store records the version, the band
    and the hold, and refuses to mix rows of another).
eval cart ``j`` (``[measure] eval_carts``)
    ``eval{j}_max_dev`` (largest ``|x_eval - x|`` over the common steps, m; a rollout that ends
    earlier than the other counts as the track length), ``eval{j}_terminated``,
    ``eval{j}_settles`` (ends within ``r +- 1``), ``eval{j}_total_reward``.

Arrays (:data:`cartpos.study.store.ARRAYS`)
-------------------------------------------
The learning curve (``samples``), the greedy rollout trimmed to its length, the eval rollouts
(``(n_eval, steps + 1)`` positions and ``(n_eval, steps)`` voltages, NaN padded), and sample 1's
round lengths and whether each round left the bounds (``rounds`` each), from which the paper's
"most carts leave within k steps" is computed for any ``k``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from cartpos.analysis.criteria import (
    DEFAULT_BAND,
    DEFAULT_HOLD,
    Task,
    cycle_mean_distance,
    task_metrics_many,
)
from cartpos.analysis.metrics import converged_after, rollout_metrics, trajectory_metrics
from cartpos.core.dynamics import off_track
from cartpos.core.schedules import epsilon_schedule
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards.potential import potential_function, shaped_reward
from cartpos.study.store import ARRAYS, Row, config_text, encode

if TYPE_CHECKING:  # the engine (numba) loads only where runs are trained, not for readers
    from cartpos.learn.engine.batch import BatchResult

BAND = 1.0
"""Half-width (m) of the settling band ``r +- 1`` of the metrics."""

LIST_METRICS: tuple[str, ...] = ("steady_positions", "cycle_voltages")
"""Metrics whose values are lists (or ``None``); every other metric is a scalar."""

_ZERO: dict[tuple, int] = {}


def epsilon_zero_step(cfg: TrainConfig) -> int:
    """First global step at which epsilon is 0 under ``cfg``'s schedule (or the horizon)."""
    n = max(cfg.max_steps, cfg.n_train + 1)
    key = (cfg.schedule, n, cfg.epsilon0, cfg.n_train, cfg.eps_min)
    if key not in _ZERO:
        eps = epsilon_schedule(cfg.schedule, n, eps0=cfg.epsilon0, n_train=cfg.n_train,
                               eps_min=cfg.eps_min)
        zero = np.flatnonzero(eps <= 0.0)
        _ZERO[key] = int(zero[0]) if zero.size else n
    return _ZERO[key]


def _cycle_voltages(voltages: np.ndarray, m: dict) -> list[float] | None:
    start, period = m["steady_start"], m["steady_period"]
    if start is None:
        return None
    v = voltages[start:start + period]
    return [float(a) for a in v] if v.size == period else None


def shaping_metrics(cfg: TrainConfig, ro) -> dict:
    """``shaped_total_reward``, ``potential_start``, ``potential_end`` of a shaped run's rollout.

    The shaped reward of step ``t`` is ``reward_t + gamma Phi(s_{t+1}) - Phi(s_t)`` with
    ``Phi = 0`` once off the track (:func:`cartpos.rewards.potential.shaped_reward`).
    """
    phi = potential_function(cfg.potential)
    values = [phi(float(x), float(v), cfg.target, cfg.dt)
              for x, v in zip(ro.positions.tolist(), ro.velocities.tolist(), strict=True)]
    if ro.terminated:
        values[-1] = 0.0
    total = 0.0
    for t, rt in enumerate(ro.rewards.tolist()):
        total += shaped_reward(rt, cfg.gamma, values[t], values[t + 1])
    return {"shaped_total_reward": total, "potential_start": values[0],
            "potential_end": values[-1]}


def run_metrics(batch: BatchResult, i: int, band: float = DEFAULT_BAND,
                hold: int = DEFAULT_HOLD) -> dict:
    """The summary metrics of run ``i`` of ``batch`` (see the module docstring).

    ``band`` (m) and ``hold`` (steps) define the task criteria's success (the study's
    ``[measure] band`` and ``hold``). :func:`chunk_metrics` of the one run.
    """
    ro = batch.greedy_rollout(i)
    task = task_metrics_many([ro], Task.of(batch.configs[i], band, hold))[0]
    return _run_metrics(batch, i, ro, task)


def chunk_metrics(batch: BatchResult, band: float = DEFAULT_BAND, hold: int = DEFAULT_HOLD,
                  rollouts: list | None = None) -> list[dict]:
    """The summary metrics of every run of ``batch``, in its order (see :func:`run_metrics`).

    The task criteria come from the criteria registry
    (:func:`cartpos.analysis.criteria.task_metrics_many`), over all the runs of one task at
    once; ``rollouts`` are the runs' greedy rollouts if already built.
    """
    n = len(batch.configs)
    ros = [batch.greedy_rollout(i) for i in range(n)] if rollouts is None else rollouts
    groups: dict[Task, list[int]] = {}
    for i, cfg in enumerate(batch.configs):
        groups.setdefault(Task.of(cfg, band, hold), []).append(i)
    task: list[dict] = [{}] * n
    for t, runs in groups.items():
        for i, m in zip(runs, task_metrics_many([ros[i] for i in runs], t), strict=True):
            task[i] = m
    return [_run_metrics(batch, i, ros[i], task[i]) for i in range(n)]


def _run_metrics(batch: BatchResult, i: int, ro, task: dict) -> dict:
    """Run ``i``'s metrics from its greedy rollout ``ro`` and its task criteria ``task``."""
    cfg = batch.configs[i]
    curve = batch.learning_curves[i]
    m = rollout_metrics(ro, cfg.target, band=BAND)
    m.update(task)
    m["cycle_voltages"] = _cycle_voltages(ro.voltages, m)
    cyc = m["steady_positions"]
    m["mean_distance"] = None if cyc is None else cycle_mean_distance(cyc, cfg.target)
    v1 = float(ro.velocities[1]) if ro.velocities.size > 1 else float("nan")
    m["v1"] = v1
    m["a1"] = (v1 - float(ro.velocities[0])) / cfg.dt
    m["final_reward"] = float(curve[-1])
    m["converged_after"] = converged_after(curve)
    m["total_steps"] = int(batch.total_steps[i])
    m["n_states"] = int(batch.n_states[i])
    cum = np.cumsum(batch.round_lengths[i])
    hit = np.flatnonzero(cum >= epsilon_zero_step(cfg))
    m["eps_zero_sample"] = int(hit[0] // cfg.rounds + 1) if hit.size else None
    if cfg.potential:
        m.update(shaping_metrics(cfg, ro))
    n_eval = 0 if batch.eval_positions is None else batch.eval_positions.shape[1]
    track = cfg.x_max - cfg.x_min
    for j in range(n_eval):
        ex = batch.eval_positions[i, j]
        ex = ex[~np.isnan(ex)]
        common = min(ex.size, ro.positions.size)
        dev = float(np.max(np.abs(ex[:common] - ro.positions[:common])))
        if ex.size != ro.positions.size:
            dev = max(dev, track)
        term = bool(batch.eval_terminated[i, j])
        s = None if term else trajectory_metrics(ex, cfg.target, cfg.dt, band=BAND)["settle_step"]
        m[f"eval{j}_max_dev"] = dev
        m[f"eval{j}_terminated"] = term
        m[f"eval{j}_settles"] = s is not None
        m[f"eval{j}_total_reward"] = float(
            sum(r for r in batch.eval_rewards[i, j].tolist() if not math.isnan(r)))
    return m


def to_json(metrics: dict) -> str:
    """Metrics as compact JSON: floats exactly (``repr``), NaN and infinities as ``null``."""
    return json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                       for k, v in metrics.items()}, sort_keys=True, separators=(",", ":"),
                      allow_nan=False)


def chunk_rows(batch: BatchResult, configs: Sequence[dict], config_ids: Sequence[str],
               band: float = DEFAULT_BAND, hold: int = DEFAULT_HOLD) -> list[Row]:
    """Every run of ``batch`` (trained with ``keep_samples`` holding 1 first) as a store row.

    Parameters
    ----------
    batch : BatchResult
    configs : list of dict
        ``batch.configs[i].to_dict()`` of each run.
    config_ids : list of str
        Their keys: the ``record_id()`` of each config with seed 0.
    band, hold : float, int
        The task's band (m) and the steps a success holds it (:func:`chunk_metrics`).
    """
    assert batch.kept_samples and batch.kept_samples[0] == 1, "sample 1 must be kept first"
    ros = [batch.greedy_rollout(i) for i in range(len(batch.configs))]
    metrics = chunk_metrics(batch, band, hold, ros)
    return [_row(batch, i, configs[i], config_ids[i], ros[i], metrics[i])
            for i in range(len(ros))]


def run_row(batch: BatchResult, i: int, config: dict, config_id: str,
            band: float = DEFAULT_BAND, hold: int = DEFAULT_HOLD) -> Row:
    """Run ``i`` of ``batch`` as a store row (:func:`chunk_rows` of the one run)."""
    ro = batch.greedy_rollout(i)
    task = task_metrics_many([ro], Task.of(batch.configs[i], band, hold))[0]
    return _row(batch, i, config, config_id, ro, _run_metrics(batch, i, ro, task))


def _row(batch: BatchResult, i: int, config: dict, config_id: str, ro, metrics: dict) -> Row:
    cfg = batch.configs[i]
    assert config["seed"] == cfg.seed
    lengths = batch.round_lengths[i, :cfg.rounds]
    first = batch.kept_positions[i, 0]
    last = first[np.arange(cfg.rounds), lengths]  # round j ends at positions[lengths[j]]
    exits = off_track(last, cfg.x_min, cfg.x_max)
    n_eval = 0 if batch.eval_positions is None else batch.eval_positions.shape[1]
    arrays = {
        "learning_curve": batch.learning_curves[i],
        "greedy_positions": ro.positions,
        "greedy_velocities": ro.velocities,
        "greedy_voltages": ro.voltages,
        "greedy_rewards": ro.rewards,
        "eval_positions": (batch.eval_positions[i] if n_eval else np.zeros(0)),
        "eval_voltages": (batch.eval_voltages[i] if n_eval else np.zeros(0)),
        "sample1_lengths": lengths,
        "sample1_exits": exits,
    }
    return Row(
        config_id=config_id,
        seed=cfg.seed,
        config=config_text(config),
        metrics=to_json(metrics),
        arrays=tuple(encode(name, arrays[name]) for name in ARRAYS),
    )

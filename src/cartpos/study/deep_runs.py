"""Deep agents' seed studies: deep runs trained by the study runner into a store.

A deep study is a :class:`~cartpos.study.spec.Study` whose cells hold a
:class:`~cartpos.deep.DeepConfig` (seed 0) instead of a tabular config
(:func:`deep_study`). The runner plans its runs into chunks of kind ``"deep"``, which a
backend executes with :func:`execute_deep_chunk` (locally in worker processes, or as Ray
tasks) while the driver alone writes the store, one chunk per transaction: a killed deep study
resumes, losing at most its chunks in flight.

A deep row holds :func:`cartpos.deep.seed_summary.result_row` of the run (and ``train_s``)
as its metrics, the training returns as ``learning_curve``, the greedy rollout, and the greedy
policy rolled on every eval cart (:func:`cartpos.learn.trajectory.rollout`, as
:func:`cartpos.report.robustness.robustness_map` rolls it) with ``eval{j}_terminated``,
``eval{j}_total_reward`` and ``eval{j}_unstable`` in the metrics, so a robustness map is read
from the store (:func:`cartpos.report.robustness.stored_map`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence

import numpy as np

from cartpos.analysis.criteria import DEFAULT_BAND, DEFAULT_HOLD, Task, task_metrics
from cartpos.analysis.metrics import rollout_metrics
from cartpos.errors import UnstableStepError
from cartpos.learn.trajectory import rollout
from cartpos.study.measure import to_json
from cartpos.study.spec import NAME_RE, Cell, Study, StudyError
from cartpos.study.store import ARRAYS, Row, encode

DEEP_KIND = "deep"
"""The chunk kind of deep runs."""


def is_deep(config) -> bool:
    """Whether ``config`` is a deep run's config (not a tabular ``TrainConfig``)."""
    from cartpos.learn.train_config import TrainConfig

    return not isinstance(config, TrainConfig)


def deep_study(name: str, configs: Sequence, seeds: range,
               eval_carts: Sequence[tuple[float, float]] = (), chunk_size: int = 1) -> Study:
    """A study of deep configs, one cell each (labelled ``"<ALGO> <observation> · <integrator>"``).

    Parameters
    ----------
    name : str
        The study's name (recorded in its store).
    configs : sequence of DeepConfig
        One per cell (their seeds are ignored).
    seeds : range
        Seeds of every cell.
    eval_carts : sequence of (float, float)
        Carts ``(alpha, beta)`` on which every greedy policy is also rolled out.
    chunk_size : int
        Runs per chunk (default 1: a deep run takes seconds to minutes).
    """
    if not NAME_RE.fullmatch(name):
        raise StudyError(f"study name {name!r} must be letters, digits, '-', '_' or '.'")
    cells = []
    for c in configs:
        c = c.replace(seed=0)
        label = f"{c.algo.upper()} {c.observation} · {c.integrator}"
        cells.append(Cell(label, "", label, (), c, c.horizon))
    return Study(name=name, title=name, source=f"<{name}>", seeds=seeds, cells=tuple(cells),
                 arms=tuple(c.arm for c in cells), strata_keys=(),
                 eval_carts=tuple((float(a), float(b)) for a, b in eval_carts),
                 chunk_size=int(chunk_size),
                 hold=min([DEFAULT_HOLD, *(c.config.horizon for c in cells)]))


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, np.nan)
    out[:a.size] = a
    return out


def deep_row(record: dict, config_id: str, eval_carts,
             task: tuple[float, int] = (DEFAULT_BAND, DEFAULT_HOLD)) -> Row:
    """Train the deep run ``record`` (a ``DeepConfig.to_dict()``) and measure it into a row.

    ``task``: the band (m) and hold (steps) of the greedy rollout's task criteria.
    """
    from cartpos.deep import DeepConfig, train_deep
    from cartpos.deep.seed_summary import result_row

    cfg = DeepConfig.from_dict(record)
    res = train_deep(cfg)
    metrics = {**result_row(res), "train_s": res.elapsed_s}
    metrics.update(task_metrics(res.greedy, Task(float(cfg.target), float(task[0]),
                                                 int(task[1]), int(cfg.horizon),
                                                 float(cfg.x_min), float(cfg.x_max))))
    t0 = time.perf_counter()
    n_eval, steps = len(eval_carts), cfg.horizon
    ev_x = np.full((n_eval, steps + 1), np.nan)
    ev_v = np.full((n_eval, steps), np.nan)
    for j, (a, b) in enumerate(eval_carts):
        try:
            ro = rollout(res.policy(), cfg.cart.replace(alpha=float(a), beta=float(b)),
                         cfg.integrator, steps, reward=cfg.reward)
        except UnstableStepError:
            metrics.update({f"eval{j}_unstable": True, f"eval{j}_terminated": False,
                            f"eval{j}_total_reward": None})
            continue
        ev_x[j] = _pad(ro.positions, steps + 1)
        ev_v[j] = _pad(ro.voltages, steps)
        metrics.update({f"eval{j}_unstable": False, f"eval{j}_terminated": bool(ro.terminated),
                        f"eval{j}_total_reward": rollout_metrics(ro, cfg.target)["total_reward"]})
    metrics["map_s"] = time.perf_counter() - t0
    g = res.greedy
    arrays = {
        "learning_curve": res.learning_curve, "greedy_positions": g.positions,
        "greedy_velocities": g.velocities, "greedy_voltages": g.voltages,
        "greedy_rewards": g.rewards, "eval_positions": ev_x, "eval_voltages": ev_v,
        "sample1_lengths": np.zeros(0), "sample1_exits": np.zeros(0),
    }
    return Row(config_id=config_id, seed=cfg.seed,
               config=json.dumps(record, sort_keys=True, separators=(",", ":")),
               metrics=to_json(metrics),
               arrays=tuple(encode(name, arrays[name]) for name in ARRAYS))


def execute_deep_chunk(chunk) -> list[Row]:
    """Train every deep run of ``chunk`` into store rows (what a backend calls for them)."""
    return [deep_row(c, cid, chunk.eval_carts, chunk.task)
            for c, cid in zip(chunk.configs, chunk.config_ids, strict=True)]

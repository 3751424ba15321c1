"""Training many runs with one result shape: the compiled engine if present, else the reference.

:func:`train_many` is the only way the study trains agents. It calls
``cartpos.engine.train_batch`` when that module imports, and otherwise loops over
:func:`cartpos.agents.qlearning.train_reference` (in a process pool over the machine's cores),
reducing every run to the same arrays the engine returns (:class:`BatchResult`). The engine
is specified to be bit-identical to the reference, so the study's numbers do not depend on
which path ran; :func:`engine_name` says which one did.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from cartpos.agents.qlearning import TrainResult, train_reference
from cartpos.config import TrainConfig
from cartpos.engine.batch import BatchResult
from cartpos.errors import check_choice
from cartpos.resources import usable_cores
from cartpos.rollout import rollout

__all__ = ["ENGINES", "BatchResult", "engine_available", "engine_name", "train_many"]

ENGINES: tuple[str, ...] = ("auto", "compiled", "reference")
"""Choices of :func:`train_many`'s ``engine``."""


def engine_available() -> bool:
    """Whether ``cartpos.engine.train_batch`` can be imported."""
    try:
        from cartpos.engine import train_batch  # noqa: F401
    except ImportError:
        return False
    return True


def engine_name(engine: str = "auto") -> str:
    """Return what ``engine`` resolves to: ``"compiled"`` or ``"reference"`` (plain Python)."""
    if engine == "auto":
        return "compiled" if engine_available() else "reference"
    return check_choice("engine", engine, ENGINES)


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, np.nan)
    out[: a.size] = a
    return out


def _reduce(result: TrainResult, keep: tuple[int, ...], eval_carts: np.ndarray) -> dict:
    """Reduce one reference run to the arrays of :class:`BatchResult` (one row each)."""
    cfg = result.config
    steps = cfg.steps
    kept = [result.sample_rounds(s) for s in keep]
    g = result.greedy
    policy = result.policy()
    ev_x, ev_vel, ev_v, ev_r, ev_t = [], [], [], [], []
    for alpha, beta in eval_carts:
        ro = rollout(policy, cfg.cart.replace(alpha=float(alpha), beta=float(beta)),
                     cfg.integrator, steps, reward=cfg.reward)
        ev_x.append(_pad(ro.positions, steps + 1))
        ev_vel.append(_pad(ro.velocities, steps + 1))
        ev_v.append(_pad(ro.voltages, steps))
        ev_r.append(_pad(ro.rewards, steps))
        ev_t.append(ro.terminated)
    shape_e = (len(eval_carts),)
    return {
        "learning_curves": result.learning_curve,
        "round_totals": result.round_totals,
        "round_lengths": result.round_lengths.astype(np.int32),
        "kept_positions": np.stack([result.positions[s] for s in kept]),
        "kept_velocities": np.stack([result.velocities[s] for s in kept]),
        "kept_voltages": np.stack([result.voltages[s] for s in kept]),
        "greedy_positions": _pad(g.positions, steps + 1),
        "greedy_velocities": _pad(g.velocities, steps + 1),
        "greedy_voltages": _pad(g.voltages, steps),
        "greedy_rewards": _pad(g.rewards, steps),
        "greedy_terminated": bool(g.terminated),
        "eval_positions": np.array(ev_x).reshape(*shape_e, steps + 1),
        "eval_velocities": np.array(ev_vel).reshape(*shape_e, steps + 1),
        "eval_voltages": np.array(ev_v).reshape(*shape_e, steps),
        "eval_rewards": np.array(ev_r).reshape(*shape_e, steps),
        "eval_terminated": np.array(ev_t, dtype=bool).reshape(shape_e),
        "total_steps": int(result.total_steps),
        "n_states": int(result.q.shape[0]),
    }


def _reference_job(args: tuple[dict, tuple[int, ...], np.ndarray]) -> dict:
    record, keep, eval_carts = args
    return _reduce(train_reference(TrainConfig.from_dict(record)), keep, eval_carts)


def _stack(configs: list[TrainConfig], rows: list[dict], keep: tuple[int, ...],
           elapsed: float) -> BatchResult:
    fields = {k: np.stack([np.asarray(r[k]) for r in rows]) for k in rows[0]}
    return BatchResult(configs=configs, kept_samples=keep, q_tables=None, elapsed_s=elapsed,
                       **fields)


def train_many(
    configs: Sequence[TrainConfig],
    keep_samples: Sequence[int],
    eval_carts,
    progress: Callable[[int], None] | None = None,
    workers: int | None = None,
    engine: str = "auto",
) -> BatchResult:
    """Train every config and return the stacked results.

    Parameters
    ----------
    configs : sequence of TrainConfig
        The runs (all with the same ``samples``, ``rounds`` and ``steps``).
    keep_samples : sequence of int
        1-based samples whose 30 rounds are kept whole (distinct, each in ``1 .. samples``).
    eval_carts : array_like, shape (n_eval, 2)
        ``(alpha, beta)`` of carts on which each run's greedy policy is also rolled out.
    progress : callable, optional
        Called with the number of runs just finished (for a progress bar).
    workers : int, optional
        Processes for the reference fallback (default: the cores available).
    engine : {"auto", "compiled", "reference"}
        ``auto`` uses the compiled engine when it imports; ``reference`` forces the loop.

    Returns
    -------
    BatchResult
        :class:`cartpos.engine.batch.BatchResult`, from the engine or built from the
        reference loop.
    """
    configs = list(configs)
    keep = tuple(int(s) for s in keep_samples)
    carts = np.asarray(eval_carts, dtype=float).reshape(-1, 2)
    t0 = time.perf_counter()
    check_choice("engine", engine, ENGINES)
    if engine == "compiled" or (engine == "auto" and engine_available()):
        from cartpos.engine import train_batch

        done = [0]

        def tick(k: int) -> None:  # the engine reports the cumulative number of runs
            if progress is not None and k > done[0]:
                progress(k - done[0])
                done[0] = k

        res = train_batch(configs, keep_samples=keep, eval_carts=carts, return_q=False,
                          progress=tick)
        tick(len(configs))
        return res
    jobs = [(c.to_dict(), keep, carts) for c in configs]
    n_workers = min(workers or usable_cores(), len(jobs))
    rows: list[dict] = []
    if n_workers <= 1:
        for job in jobs:
            rows.append(_reference_job(job))
            if progress is not None:
                progress(1)
    else:
        with ProcessPoolExecutor(max_workers=n_workers) as pool:
            for row in pool.map(_reference_job, jobs, chunksize=1):
                rows.append(row)
                if progress is not None:
                    progress(1)
    return _stack(configs, rows, keep, time.perf_counter() - t0)

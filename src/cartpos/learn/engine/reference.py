"""Runs trained by the reference loop, laid out as the compiled engine lays them out.

:func:`reference_outputs` trains configs with :func:`cartpos.learn.qlearning.train_reference`
and lays their results out as the kernels do (:class:`~cartpos.learn.engine.pack.Outputs`), with the
greedy policy rolled on every eval cart by :func:`cartpos.learn.trajectory.rollout`. It is the one
adapter from the reference loop to the engine's arrays: :func:`cartpos.learn.engine.train_batch`
uses it for a user reward numba cannot compile, and :func:`reference_batch` (the reference
engine of the study runner) for every run, spread over processes. Both engines give the same
bits, so a :class:`~cartpos.learn.engine.batch_result.BatchResult` does not depend on which one ran.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from cartpos.errors import NonFiniteError, RewardError
from cartpos.learn.engine.batch_result import BatchResult
from cartpos.learn.engine.pack import Outputs
from cartpos.learn.finite_checks import greedy_label
from cartpos.learn.qlearning import rollout_reward, train_reference
from cartpos.learn.train_config import TrainConfig
from cartpos.learn.trajectory import rollout


def reference_outputs(configs: Sequence[TrainConfig], kept: tuple[int, ...],
                      carts: np.ndarray | None, return_q: bool):
    """Train ``configs`` with the reference, in order, into fresh :class:`Outputs`.

    Returns
    -------
    Outputs
        The runs' arrays.
    list
        ``(q, keys)`` per run if ``return_q`` (else ``None`` entries).
    tuple or None
        ``(j, error)`` of the first run ``j`` that failed a check (training stops there).
    """
    c0 = configs[0]
    n_eval = 0 if carts is None else carts.shape[0]
    out = Outputs.empty(len(configs), c0.samples, c0.rounds, c0.steps, len(kept), n_eval)
    tables: list = [None] * len(configs)
    for j, c in enumerate(configs):
        try:
            res = train_reference(c)
            runs = []
            for e in range(n_eval):
                a, b = (float(w) for w in carts[e])
                runs.append(rollout(res.policy(), c.cart.replace(alpha=a, beta=b),
                                    c.integrator, c.steps, reward=rollout_reward(c),
                                    label=greedy_label(c.seed, (a, b))))
        except (RewardError, NonFiniteError) as exc:
            return out, tables, (j, exc)
        out.totals[j] = res.round_totals
        out.lengths[j] = res.round_lengths
        for m, s in enumerate(kept):
            rows = res.sample_rounds(s)
            out.kpos[j, m] = res.positions[rows]
            out.kvel[j, m] = res.velocities[rows]
            out.kvlt[j, m] = res.voltages[rows]
        g = res.greedy
        _put_rollout(g, out.gpos[j], out.gvel[j], out.gvlt[j], out.grew[j])
        out.gterm[j] = g.terminated
        for e, ro in enumerate(runs):
            _put_rollout(ro, out.epos[j, e], out.evel[j, e], out.evlt[j, e], out.erew[j, e])
            out.eterm[j, e] = ro.terminated
        out.tsteps[j] = res.total_steps
        out.nstates[j] = res.q.shape[0]
        if return_q:
            tables[j] = (res.q, res.keys)
    return out, tables, None


def _put_rollout(ro, pos: np.ndarray, vel: np.ndarray, vlt: np.ndarray,
                 rew: np.ndarray) -> None:
    n = ro.voltages.size
    pos[:n + 1] = ro.positions
    vel[:n + 1] = ro.velocities
    vlt[:n] = ro.voltages
    rew[:n] = ro.rewards


def _reference_one(args: tuple[dict, tuple[int, ...], np.ndarray | None]):
    """Train one run (a config record) into :class:`Outputs` (a process-pool job)."""
    from cartpos.rewards.rng_guard import check_rng

    record, kept, carts = args
    check_rng("a user reward in this worker process")
    out, _, bad = reference_outputs([TrainConfig.from_dict(record)], kept, carts, False)
    check_rng(f"reward {record.get('reward', 'sparse')!r} called while training")
    return out, (None if bad is None else bad[1])


def reference_batch(configs: Sequence[TrainConfig], keep_samples: Sequence[int] = (),
                    eval_carts: np.ndarray | None = None, workers: int = 1):
    """Train every config with the reference loop into one :class:`BatchResult`.

    The same arrays, to the bit, as :func:`cartpos.learn.engine.train_batch` of the same configs
    (no Q-tables).

    Parameters
    ----------
    configs : sequence of TrainConfig
        The runs (sharing ``samples``, ``rounds`` and ``steps``).
    keep_samples : sequence of int
        1-based samples whose rounds are kept whole.
    eval_carts : array_like, optional
        ``(n_eval, 2)`` carts ``(alpha, beta)`` on which each greedy policy is also rolled.
    workers : int
        Processes the runs are spread over (1: in this process).

    Raises
    ------
    RewardError, NonFiniteError
        The first run, in config order, that fails a check.
    """
    t0 = time.perf_counter()
    configs = list(configs)
    kept = tuple(int(s) for s in keep_samples)
    carts = None if eval_carts is None else np.asarray(eval_carts, float).reshape(-1, 2)
    c0 = configs[0]
    n_eval = 0 if carts is None else carts.shape[0]
    out = Outputs.empty(len(configs), c0.samples, c0.rounds, c0.steps, len(kept), n_eval)
    jobs = [(c.to_dict(), kept, carts) for c in configs]
    n_workers = max(1, min(int(workers), len(jobs)))
    if n_workers == 1:
        parts = map(_reference_one, jobs)
        pool = None
    else:
        pool = ProcessPoolExecutor(max_workers=n_workers)
        parts = pool.map(_reference_one, jobs, chunksize=1)
    try:
        for i, (part, error) in enumerate(parts):
            if error is not None:
                raise error
            out.put(np.array([i]), part)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return BatchResult.from_outputs(configs, out, kept, carts is not None, None,
                                    time.perf_counter() - t0)

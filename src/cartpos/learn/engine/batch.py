"""Driving the compiled kernels: the public :func:`train_batch` and :func:`train_one`.

A batch may mix every kind of reward. Built-in rewards run in one kernel call per chunk of
runs, expressions in calls of their own (the kernels' program specialisation), runs of a user
function in calls of their own (the function is the call's ``ufn``); a user function numba
cannot compile is trained by the reference
(:mod:`cartpos.learn.engine.reference`), with one line on stderr saying so. Every run is checked at
every step (:mod:`cartpos.learn.finite_checks`); the first run, in config order, that fails a check
raises the reference's error (:mod:`cartpos.learn.engine.failures`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from cartpos.errors import ConfigError
from cartpos.infra.pages import mapped_zeros
from cartpos.learn.engine import kernels as K
from cartpos.learn.engine.batch_result import BatchResult
from cartpos.learn.engine.compile import ensure_compiled, specialisation_of
from cartpos.learn.engine.dense import dense_args, dense_cells
from cartpos.learn.engine.failures import kernel_error
from cartpos.learn.engine.pack import (
    REFERENCE,
    Outputs,
    RewardPlan,
    draw,
    eval_params,
    pack,
    pack_potentials,
    reward_plan,
    variant_args,
    variant_key,
)
from cartpos.learn.engine.reference import reference_outputs
from cartpos.learn.engine.user_cfunc import fallback_note
from cartpos.learn.qlearning import TrainResult, train_reference
from cartpos.learn.train_config import TrainConfig
from cartpos.learn.trajectory import Rollout
from cartpos.rewards import trial_call

DEFAULT_CHUNK = 128
"""Runs whose random draws are held in memory at once."""

TASKS_PER_THREAD = 4
"""Kernel calls a chunk is cut into per worker thread (threads take them as they free up)."""

RUNS_PER_TASK = 8
"""Fewest runs of such a call beyond one per thread: each call starts a fresh workspace and
grows it again (for a large table, as much work as a small run)."""

Q_ARENA_ROWS = 1024
"""Rows per run of the first-pass Q-table copy buffer when ``return_q`` (see train_batch)."""


# ---------------------------------------------------------------------- rewards
def engine_plan(config: TrainConfig) -> RewardPlan:
    """Check ``config`` is a :class:`TrainConfig`; return its reward's :class:`RewardPlan`.

    A user reward is loaded, called once on a trial step (:func:`cartpos.rewards.trial_call`)
    and compiled; its plan's code is :data:`~cartpos.learn.engine.pack.REFERENCE` when numba cannot
    compile it.

    Raises
    ------
    ConfigError
        If ``config`` is not a TrainConfig.
    UnknownNameError, RewardError
        If a user reward cannot be loaded or fails its trial call.
    """
    if not isinstance(config, TrainConfig):
        raise ConfigError(f"expected a TrainConfig, got {type(config).__name__}")
    trial_call(config.reward, config.cart, config.integrator, config.voltages[0])
    return reward_plan(config.reward)


def check_engine_config(config: TrainConfig) -> RewardPlan:
    """The :class:`RewardPlan` of ``config`` if the compiled engine can run it.

    Raises
    ------
    ConfigError
        If ``config`` is not a TrainConfig, or its reward is a user function numba cannot
        compile (it needs the reference engine; :func:`train_batch` would train it so).
    UnknownNameError, RewardError
        As :func:`engine_plan`.
    """
    plan = engine_plan(config)
    if plan.code == REFERENCE:
        raise ConfigError(f"reward {config.reward!r} cannot run in the compiled engine (numba: "
                          f"{plan.reason}); it needs engine 'reference'")
    return plan


def _plans(configs: Sequence[TrainConfig]) -> dict[str, RewardPlan]:
    plans: dict[str, RewardPlan] = {}
    for c in configs:
        if not isinstance(c, TrainConfig):
            raise ConfigError(f"expected a TrainConfig, got {type(c).__name__}")
        if c.reward not in plans:
            plans[c.reward] = engine_plan(c)
            if plans[c.reward].code == REFERENCE:
                fallback_note(c.reward, plans[c.reward].reason)
    return plans


def _groups(configs: Sequence[TrainConfig], plans: dict[str, RewardPlan],
            chunk: int, dense: bool = True) -> list[tuple[RewardPlan | None, np.ndarray]]:
    """Chunks of run indices (ascending) sharing one kernel call: ``(plan, idx)``.

    ``plan`` is None for built-ins and for expressions (the call's ``ufn`` is unused; each
    chunk holds one kind only), the user function's plan, or a REFERENCE plan.
    """
    order: dict[object, list[int]] = {}
    plan_of: dict[object, RewardPlan | None] = {}
    for i, c in enumerate(configs):
        plan = plans[c.reward]
        if plan.code < K.REWARD_PROGRAM and plan.code != REFERENCE:
            kind: object = None
        elif plan.code == K.REWARD_PROGRAM:
            kind = K.REWARD_PROGRAM
        else:
            kind = c.reward
        # shaped and unshaped runs, each set of variant switches, and runs with a dense table
        # (cartpos.learn.engine.dense) in chunks of their own
        key = (kind, bool(c.potential), variant_key(c), dense and dense_cells(c) is not None)
        order.setdefault(key, []).append(i)
        plan_of[key] = plan if isinstance(kind, str) else None
    out = []
    for key, idx in order.items():
        arr = np.asarray(idx, dtype=np.int64)
        for lo in range(0, arr.size, chunk):
            out.append((plan_of[key], arr[lo:lo + chunk]))
    return out


def _progress_callback(progress, total: int):
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="training", unit="run", file=sys.stderr, delay=0.5)
        return (lambda k: bar.update(k - bar.n)), bar.close
    if callable(progress):
        return progress, (lambda: None)
    return (lambda k: None), (lambda: None)


def _checked_arguments(configs: list[TrainConfig], keep_samples: Sequence[int],
                       eval_carts, threads: int | None, chunk_size: int
                       ) -> tuple[tuple[int, ...], np.ndarray | None]:
    """Refuse bad :func:`train_batch` arguments; return the kept samples and the eval carts.

    Raises
    ------
    ConfigError
        On mismatched protocols, bad ``keep_samples``/``eval_carts``/``threads``/
        ``chunk_size``.
    """
    c0 = configs[0]
    samples, rounds, steps = c0.samples, c0.rounds, c0.steps
    for c in configs:
        if (c.samples, c.rounds, c.steps) != (samples, rounds, steps):
            raise ConfigError(
                "all configs of a batch must share samples/rounds/steps: "
                f"({samples}, {rounds}, {steps}) vs ({c.samples}, {c.rounds}, {c.steps}) "
                f"(seed {c.seed})"
            )
    kept = tuple(int(s) for s in keep_samples)
    for s in kept:
        if not 1 <= s <= samples:
            raise ConfigError(f"keep_samples entry {s} is outside 1..{samples}")
    if len(set(kept)) != len(kept):
        raise ConfigError(f"keep_samples has duplicates: {kept}")
    if int(chunk_size) != chunk_size or chunk_size < 1:
        raise ConfigError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    carts = None
    if eval_carts is not None:
        carts = np.asarray(eval_carts, dtype=np.float64)
        if carts.ndim != 2 or carts.shape[1] != 2:
            raise ConfigError(f"eval_carts must have shape (n, 2) of (alpha, beta), got "
                              f"{carts.shape}")
    if threads is not None and (int(threads) != threads or threads < 1):
        raise ConfigError(f"threads must be a positive integer, got {threads!r}")
    return kept, carts


# ---------------------------------------------------------------------- public API
def train_batch(
    configs: Sequence[TrainConfig],
    *,
    keep_samples: Sequence[int] = (),
    eval_carts: np.ndarray | None = None,
    return_q: bool = False,
    threads: int | None = None,
    progress: bool | Callable[[int], None] = False,
    chunk_size: int = DEFAULT_CHUNK,
    dense: bool = True,
) -> BatchResult:
    """Train many runs with the compiled engine, in parallel over runs.

    Every run is bit-identical to :func:`cartpos.learn.qlearning.train_reference` of its
    config. Configs may mix rewards (built-in, expressions, user functions), integrators,
    cart parameters, learning parameters, schedules, keyings and voltage sets, but must share
    ``samples``, ``rounds`` and ``steps``. A user function numba cannot compile is trained
    with the reference engine (one line on stderr says so).

    Parameters
    ----------
    configs : sequence of TrainConfig
        The runs.
    keep_samples : sequence of int
        1-based samples whose round trajectories to keep (all rounds of each).
    eval_carts : array_like, optional
        ``(n_eval, 2)`` carts ``(alpha, beta)`` (1/s, m/(s^2 V)) on which to roll each run's
        greedy policy, with the run's integrator, dt, target, bounds and start.
    return_q : bool
        Also return every run's ``(q, keys)``.
    threads : int, optional
        Worker threads, each running the kernel without the GIL (default: numba's
        ``NUMBA_NUM_THREADS``, the cores).
    progress : bool or callable
        ``True`` for a tqdm bar on stderr, or a callable given the number of runs done.
    chunk_size : int
        Runs whose random draws are held at once (bounds memory).
    dense : bool
        Index the Q-table directly where the runs' states are known to fill a small bounded
        range (:mod:`cartpos.learn.engine.dense`; binned and integer states); False: always
        through the hash table. The outputs are the same bits either way.

    Returns
    -------
    BatchResult

    Raises
    ------
    ConfigError
        On mismatched protocols, bad ``keep_samples``/``eval_carts``/``threads``.
    RewardError, UnknownNameError
        If a user reward cannot be loaded, raises or returns a non-number.
    NonFiniteError
        At the first run (in config order) whose state, reward or Q-value stops being finite
        (see :mod:`cartpos.learn.finite_checks`), with the reference's message.
    """
    t_start = time.perf_counter()
    configs = list(configs)
    if not configs:
        raise ConfigError("train_batch needs at least one config")
    plans = _plans(configs)
    kept, carts = _checked_arguments(configs, keep_samples, eval_carts, threads, chunk_size)
    samples, rounds, steps = configs[0].samples, configs[0].rounds, configs[0].steps
    ensure_compiled(**specialisation_of(configs))

    n = len(configs)
    na_max = max(len(c.voltages) for c in configs)
    keep_slot = np.full(samples, -1, np.int64)
    for j, s in enumerate(kept):
        keep_slot[s - 1] = j
    n_eval = 0 if carts is None else carts.shape[0]
    out = Outputs.empty(n, samples, rounds, steps, len(kept), n_eval)
    q_tables: list | None = [None] * n if return_q else None
    failed: tuple[int, Exception] | None = None

    tick, close = _progress_callback(progress, n)
    done = 0
    n_threads = numba.config.NUMBA_NUM_THREADS if threads is None else \
        min(int(threads), numba.config.NUMBA_NUM_THREADS)
    pool = ThreadPoolExecutor(n_threads) if n_threads > 1 and n > 1 else None
    try:
        jobs = _groups(configs, plans, int(chunk_size), dense)

        # two draw buffers, reused in turn: at most two chunks are in flight (one training,
        # the next drawn), and fresh memory costs more than the draws on some machines
        buffers: list[np.ndarray | None] = [None, None]

        def kernel_job(g: int, draw_pool) -> _KernelChunk:
            plan, idx = jobs[g]
            kc = _KernelChunk(idx, [configs[i] for i in idx], plans, plan, na_max, samples,
                              rounds, steps, keep_slot, carts, return_q, not dense,
                              draw_pool, out, buffers[g % 2])
            buffers[g % 2] = kc.buffer
            return kc.start(pool, n_threads)

        def is_kernel(g: int) -> bool:
            return g < len(jobs) and (jobs[g][0] is None or jobs[g][0].code != REFERENCE)

        ahead: dict[int, _KernelChunk] = {}
        for g, (_plan, idx) in enumerate(jobs):
            if g not in ahead and failed is not None:
                # only runs before the failed one can still fail first
                idx = idx[idx < failed[0]]
                if idx.size == 0:
                    continue
            if not is_kernel(g):
                chunk = [configs[i] for i in idx]
                part, tables, bad = reference_outputs(chunk, kept, carts, return_q)
                if bad is not None:
                    failed = (int(idx[bad[0]]), bad[1])
            else:
                kc = ahead.pop(g, None) or kernel_job(g, pool)
                if pool is not None and failed is None and is_kernel(g + 1):
                    # pack and draw the next chunk, and queue it, while this one trains
                    ahead[g + 1] = kernel_job(g + 1, None)
                part, tables = kc.finish()
                idx, chunk = kc.idx, kc.chunk
                bad = np.flatnonzero(part.errs[:, 0])
                if bad.size:
                    j = int(bad[0])
                    if failed is None or idx[j] < failed[0]:
                        failed = (int(idx[j]), kernel_error(chunk[j], part.errs[j],
                                                            part.errv[j], carts))
                if part is kc.part and kc.in_place:
                    part = None  # the kernel wrote these rows of out itself
            if part is not None:
                out.put(idx, part)
            if return_q:
                for j, i in enumerate(idx):
                    q_tables[i] = tables[j]
            done += idx.size
            tick(done)
    finally:
        if pool is not None:
            pool.shutdown()
        close()
    if failed is not None:
        raise failed[1]

    return BatchResult.from_outputs(configs, out, kept, carts is not None, q_tables,
                                    time.perf_counter() - t_start)


class _KernelChunk:
    """One chunk's call of the kernel: packed, started on the worker threads, finished.

    The kernel is :func:`~cartpos.learn.engine.kernels.batch_kernel`. Packing (and drawing
    the randomness, on ``draw_pool`` if given, into ``buffer`` if it is large enough; the
    array used is kept as :attr:`buffer`) happens at construction. The kernel writes the
    rows of ``out`` itself when the chunk's runs are consecutive rows (:attr:`in_place`),
    else arrays of the chunk's own. :meth:`start` queues
    the chunk's runs on ``pool`` as up to :data:`TASKS_PER_THREAD` tasks per thread of at
    least :data:`RUNS_PER_TASK` runs (each task trains every ``tasks``-th run, so a thread
    that ends early takes the next task, and the next chunk's tasks, instead of waiting), or
    trains them at once without a pool; :meth:`finish` waits for them. A run's outputs do not
    depend on which task trains it. On the chunk's dense tables
    (:mod:`cartpos.learn.engine.dense`) if every run has one, unless ``hashed``; on the hash
    table otherwise, and again should a state lack a
    cell.
    """

    def __init__(self, idx: np.ndarray, chunk: list[TrainConfig], plans: dict[str, RewardPlan],
                 plan: RewardPlan | None, na_max: int, samples: int, rounds: int, steps: int,
                 keep_slot: np.ndarray, carts: np.ndarray | None, return_q: bool,
                 hashed: bool = False, draw_pool=None, out: Outputs | None = None,
                 buffer: np.ndarray | None = None) -> None:
        self.idx, self.chunk, self.hashed = idx, chunk, hashed
        self.redo = (plans, plan, na_max, samples, rounds, steps, keep_slot, carts, return_q)
        m = len(chunk)
        ip, fp, volts, progs, images = pack(chunk, plans, na_max)
        acts = draw(chunk, ip, draw_pool, buffer)
        self.buffer = buffer if buffer is not None and acts.base is buffer else acts
        ev = eval_params(chunk, carts)
        n_kept = int(np.count_nonzero(keep_slot >= 0))
        lo = int(idx[0])
        self.in_place = out is not None and int(idx[-1]) - lo + 1 == m
        self.part = out.rows(lo, lo + m) if self.in_place else \
            Outputs.empty(m, samples, rounds, steps, n_kept, ev.shape[1])
        self.cap = Q_ARENA_ROWS if return_q else 0
        self.q_out = mapped_zeros((m, self.cap, na_max))
        self.k_out = mapped_zeros((m, self.cap, 2), np.int64)
        ufn = K.no_function if plan is None else plan.ufn
        pprogs, pimages = pack_potentials(chunk)
        self.dense = None if hashed else dense_args(chunk)
        self.args = (ip, fp, volts, acts, progs, images, ufn, samples, rounds, steps,
                     keep_slot, *self.part.kernel_args(ev), self.q_out, self.k_out, pprogs,
                     pimages, *variant_args(chunk),
                     K.NO_DENSE if self.dense is None else self.dense)
        self.futures: list = []
        self.pool, self.n_threads = None, 1

    def start(self, pool, n_threads: int) -> _KernelChunk:
        """Queue the chunk's tasks on ``pool`` (None: train them now, on this thread)."""
        self.pool, self.n_threads = pool, n_threads
        m = len(self.chunk)
        tasks = min(m, TASKS_PER_THREAD * n_threads, max(n_threads, m // RUNS_PER_TASK))
        if pool is None or tasks == 1:
            K.batch_kernel(0, 1, *self.args)
        else:  # the kernel runs without the GIL
            self.futures = [pool.submit(K.batch_kernel, t, tasks, *self.args)
                            for t in range(tasks)]
        return self

    def finish(self) -> tuple[Outputs, list]:
        """Wait for the chunk's runs; return their outputs and (``return_q``) Q-tables."""
        for f in self.futures:
            f.result()
        part, chunk = self.part, self.chunk
        if self.dense is not None and np.any(part.errs[:, 0] == K.DENSE_MISS):
            # a state without a cell (cartpos.learn.engine.dense guessed wrong): the hash table
            ensure_compiled(**specialisation_of(chunk))
            again = _KernelChunk(self.idx, chunk, *self.redo, hashed=True)
            return again.start(self.pool, self.n_threads).finish()
        tables: list = [None] * len(chunk)
        if self.cap:
            for j in range(len(chunk)):
                ns, na = int(part.nstates[j]), len(chunk[j].voltages)
                if part.errs[j, 0] != 0:
                    continue
                if ns <= self.cap:
                    tables[j] = (self.q_out[j, :ns, :na].copy(), self.k_out[j, :ns].copy())
                else:  # too big for the copy buffer: train it again, alone, exactly
                    tables[j] = _single(chunk[j], self.hashed)[1:]
        return part, tables


def _single(config: TrainConfig, hashed: bool = False):
    """Train one run on the calling thread, keeping every round; return arrays and Q.

    The reward must run in the compiled engine (its plan's code is not REFERENCE). On its
    dense table if it has one (:mod:`cartpos.learn.engine.dense`), unless ``hashed``.
    """
    plan = check_engine_config(config)
    dense = None if hashed else dense_args([config])
    ensure_compiled(**specialisation_of(config))
    S, R, T = config.samples, config.rounds, config.steps
    ip, fp, volts, progs, images = pack([config], {config.reward: plan}, len(config.voltages))
    acts = draw([config], ip)
    ev = eval_params([config], None)
    part = Outputs.empty(1, S, R, T, S, 0)
    keep_slot = np.arange(S, dtype=np.int64)
    ufn = K.no_function if plan.ufn is None else plan.ufn
    na = len(config.voltages)
    flat_q, flat_keys, ns = K.batch_kernel(
        0, 1, ip, fp, volts, acts, progs, images, ufn, S, R, T, keep_slot,
        *part.kernel_args(ev), np.zeros((1, 0, na)), np.zeros((1, 0, 2), np.int64),
        *pack_potentials([config]), *variant_args([config]),
        K.NO_DENSE if dense is None else dense)
    if part.errs[0, 0] == K.DENSE_MISS:  # a state without a cell: the hash table
        return _single(config, hashed=True)
    if part.errs[0, 0] != 0:
        raise kernel_error(config, part.errs[0], part.errv[0], None)
    return part, flat_q[:ns * na].reshape(ns, na).copy(), flat_keys[:2 * ns].reshape(ns, 2).copy()


def train_one(config: TrainConfig) -> TrainResult:
    """Train one run with the compiled engine: bit-identical to ``train_reference(config)``.

    A user reward numba cannot compile is trained by the reference (one line on stderr says
    so).

    Raises
    ------
    RewardError, UnknownNameError, NonFiniteError
        As :func:`train_batch`.
    """
    plan = engine_plan(config)
    if plan.code == REFERENCE:
        fallback_note(config.reward, plan.reason)
        return train_reference(config)
    part, q, keys = _single(config)
    S, R, T = config.samples, config.rounds, config.steps
    totals = part.totals[0]
    n = int(np.count_nonzero(~np.isnan(part.gvlt[0])))
    greedy = Rollout(
        positions=part.gpos[0, :n + 1].copy(),
        velocities=part.gvel[0, :n + 1].copy(),
        voltages=part.gvlt[0, :n].copy(),
        rewards=part.grew[0, :n].copy(),
        terminated=bool(part.gterm[0]),
        dt=config.cart.dt,
    )
    return TrainResult(
        config=config,
        learning_curve=totals.reshape(S, R).mean(axis=1),
        round_totals=totals,
        round_lengths=part.lengths[0],
        positions=part.kpos[0].reshape(S * R, T + 1),
        velocities=part.kvel[0].reshape(S * R, T + 1),
        voltages=part.kvlt[0].reshape(S * R, T),
        q=q,
        keys=keys,
        greedy=greedy,
        total_steps=int(part.tsteps[0]),
    )

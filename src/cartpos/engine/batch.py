"""Driving the compiled kernels: packing configs, drawing randomness, collecting results.

Randomness is drawn here, outside the kernels, with the reference's own functions
(:func:`cartpos.agents.qlearning.exploration_schedule` and
:func:`~cartpos.agents.qlearning.draw_exploration`), one chunk of runs at a time, so memory
stays bounded by the chunk size whatever the number of runs. Each draw is folded into one
``int32`` per exploration step: the random action where the reference explores
(``u[t] <= eps[t]``), else -1.
"""

from __future__ import annotations

import os
import sys
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from cartpos.agents.qlearning import (
    Rollout,
    TrainResult,
    draw_exploration,
    exploration_schedule,
)
from cartpos.agents.schedules import epsilon_schedule
from cartpos.config import TrainConfig
from cartpos.dynamics import CartParams, check_stable, integrator_code
from cartpos.engine import kernels as K
from cartpos.engine.jitted import physics_fingerprint
from cartpos.errors import ConfigError
from cartpos.io import write_text
from cartpos.rewards import reward_code

DEFAULT_CHUNK = 128
"""Runs whose random draws are held in memory at once."""

Q_ARENA_ROWS = 1024
"""Rows per run of the first-pass Q-table copy buffer when ``return_q`` (see train_batch)."""


@dataclass
class BatchResult:
    """What :func:`train_batch` returns: per-run arrays, one row per config.

    Attributes
    ----------
    configs : list of TrainConfig
        The runs, in order.
    learning_curves : numpy.ndarray
        ``(runs, samples)`` mean round total per sample.
    round_totals : numpy.ndarray
        ``(runs, samples * rounds)`` total reward of every round.
    round_lengths : numpy.ndarray
        ``(runs, samples * rounds)`` ``int32`` steps of every round.
    kept_samples : tuple of int
        1-based samples whose rounds' trajectories are kept.
    kept_positions, kept_velocities : numpy.ndarray
        ``(runs, len(kept_samples), rounds, steps + 1)`` in m and m/s, NaN after a round ends.
    kept_voltages : numpy.ndarray
        ``(runs, len(kept_samples), rounds, steps)`` in V, NaN after a round ends.
    greedy_positions, greedy_velocities : numpy.ndarray
        ``(runs, steps + 1)``: the validation rollout (epsilon 0, no learning), NaN padded.
    greedy_voltages, greedy_rewards : numpy.ndarray
        ``(runs, steps)``, NaN padded.
    greedy_terminated : numpy.ndarray
        ``(runs,)`` bool: the validation rollout left the bounds.
    eval_positions : numpy.ndarray or None
        ``(runs, n_eval, steps + 1)``: the greedy policy on cart ``eval_carts[j]``.
    eval_voltages : numpy.ndarray or None
        ``(runs, n_eval, steps)``.
    eval_terminated : numpy.ndarray or None
        ``(runs, n_eval)`` bool.
    total_steps : numpy.ndarray
        ``(runs,)`` ``int64`` agent steps of training.
    n_states : numpy.ndarray
        ``(runs,)`` ``int64`` rows of the final Q-table.
    q_tables : list of (numpy.ndarray, numpy.ndarray) or None
        ``(q, keys)`` of every run if ``return_q``.
    elapsed_s : float
        Wall time of the call, in s.
    eval_velocities, eval_rewards : numpy.ndarray or None
        ``(runs, n_eval, steps + 1)`` and ``(runs, n_eval, steps)``, NaN padded.
    """

    configs: list[TrainConfig]
    learning_curves: np.ndarray
    round_totals: np.ndarray
    round_lengths: np.ndarray
    kept_samples: tuple[int, ...]
    kept_positions: np.ndarray
    kept_velocities: np.ndarray
    kept_voltages: np.ndarray
    greedy_positions: np.ndarray
    greedy_velocities: np.ndarray
    greedy_voltages: np.ndarray
    greedy_rewards: np.ndarray
    greedy_terminated: np.ndarray
    eval_positions: np.ndarray | None
    eval_voltages: np.ndarray | None
    eval_terminated: np.ndarray | None
    total_steps: np.ndarray
    n_states: np.ndarray
    q_tables: list[tuple[np.ndarray, np.ndarray]] | None
    elapsed_s: float
    eval_velocities: np.ndarray | None = None
    eval_rewards: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.configs)

    def greedy_rollout(self, i: int) -> Rollout:
        """The validation rollout of run ``i``, trimmed, as a :class:`Rollout`."""
        n = int(np.count_nonzero(~np.isnan(self.greedy_voltages[i])))
        return Rollout(
            positions=self.greedy_positions[i, :n + 1].copy(),
            velocities=self.greedy_velocities[i, :n + 1].copy(),
            voltages=self.greedy_voltages[i, :n].copy(),
            rewards=self.greedy_rewards[i, :n].copy(),
            terminated=bool(self.greedy_terminated[i]),
            dt=self.configs[i].dt,
        )

    def eval_rollout(self, i: int, j: int) -> Rollout:
        """The greedy policy of run ``i`` on eval cart ``j``, trimmed, as a :class:`Rollout`."""
        if self.eval_positions is None:
            raise ConfigError("this batch was trained without eval_carts")
        n = int(np.count_nonzero(~np.isnan(self.eval_voltages[i, j])))
        return Rollout(
            positions=self.eval_positions[i, j, :n + 1].copy(),
            velocities=self.eval_velocities[i, j, :n + 1].copy(),
            voltages=self.eval_voltages[i, j, :n].copy(),
            rewards=self.eval_rewards[i, j, :n].copy(),
            terminated=bool(self.eval_terminated[i, j]),
            dt=self.configs[i].dt,
        )


# ---------------------------------------------------------------------- stale-cache guard
_CHECKED = False


def _check_cache() -> None:
    """Flush the kernels' on-disk cache if dynamics/rewards/keying changed since it was made.

    numba invalidates a cached function only when *its own* file changes, but the kernels
    embed the compiled physics of :mod:`cartpos.dynamics` and :mod:`cartpos.rewards`; a stamp
    of those sources next to the cache keeps a stale kernel from being loaded.
    """
    global _CHECKED
    if _CHECKED:
        return
    _CHECKED = True
    fp = physics_fingerprint()
    dispatchers = [getattr(K, n) for n in dir(K)]
    dispatchers = [d for d in dispatchers if isinstance(d, numba.core.registry.CPUDispatcher)]
    cache = getattr(K.batch_kernel, "_cache", None)
    path = getattr(cache, "cache_path", None)
    if not path:
        return
    stamp = os.path.join(path, "cartpos_engine_physics.sha256")
    try:
        with open(stamp, encoding="ascii") as fh:
            old = fh.read().strip()
    except OSError:
        old = None
    if old == fp and any(n.startswith("kernels.batch_kernel-") and n.endswith(".nbc")
                         for n in os.listdir(path)):
        return
    sys.stderr.write("cartpos: compiling the training engine (first use after an install or a "
                     f"physics change, about 30 s; cached in {path})\n")
    if old is not None and old != fp:
        for d in dispatchers:
            try:
                d._cache.flush()
            except Exception:  # pragma: no cover - best effort on exotic caches
                pass
    try:
        os.makedirs(path, exist_ok=True)
        write_text(Path(stamp), fp + "\n")
    except OSError:  # pragma: no cover - read-only install: nothing cached there either
        pass


# ---------------------------------------------------------------------- packing
def check_engine_config(config: TrainConfig) -> int:
    """Return the engine reward code of ``config``, or raise :class:`ConfigError`."""
    if not isinstance(config, TrainConfig):
        raise ConfigError(f"expected a TrainConfig, got {type(config).__name__}")
    code = reward_code(config.reward)
    if code < 0:
        raise ConfigError(
            f"the fast engine only knows the built-in rewards (quadratic, tent, sparse); "
            f"reward {config.reward!r} needs engine 'reference'"
        )
    return code


def _pack(configs: Sequence[TrainConfig], na_max: int) -> tuple[np.ndarray, ...]:
    n = len(configs)
    ip = np.zeros((n, K.N_IP), np.int64)
    fp = np.zeros((n, K.N_FP), np.float64)
    volts = np.zeros((n, na_max), np.float64)
    for i, c in enumerate(configs):
        kg = c.keying
        ip[i, K.IP_INTEGRATOR] = integrator_code(c.integrator)
        ip[i, K.IP_REWARD] = reward_code(c.reward)
        ip[i, K.IP_KEYING] = kg.code
        ip[i, K.IP_USE_V] = int(kg.use_velocity)
        ip[i, K.IP_N_ACTIONS] = len(c.voltages)
        p = c.cart
        xv, xV, vv, vV = p.zoh
        fp[i] = (p.dt, p.alpha, p.beta, p.target, p.x_min, p.x_max, p.x0, p.v0, xv, xV, vv, vV,
                 c.lr, c.gamma, kg.width if kg.kind == "bins" else 1.0,
                 kg.vwidth if kg.kind == "bins" else 1.0)
        volts[i, :len(c.voltages)] = c.voltages
    return ip, fp, volts


def fast_schedule(c: TrainConfig) -> np.ndarray:
    """``exploration_schedule(c)``, evaluated only over the steps that can be positive.

    The ``lin`` and ``linear`` schedules are 0 from ``t = n_train`` on and every entry is
    computed on its own, so evaluating ``min(max_steps, n_train + 1)`` steps and trimming as
    :func:`~cartpos.agents.qlearning.exploration_schedule` does gives the same array.
    """
    if c.schedule in ("lin", "linear"):
        n = min(c.max_steps, c.n_train + 1)
        eps = epsilon_schedule(c.schedule, n, eps0=c.epsilon0, n_train=c.n_train,
                               eps_min=c.eps_min)
        positive = np.flatnonzero(eps > 0.0)
        m = int(positive[-1]) + 1 if positive.size else 0
        return np.ascontiguousarray(eps[:m])
    return exploration_schedule(c)


_SCHEDULES: OrderedDict[tuple, np.ndarray] = OrderedDict()
_SCHEDULES_MAX = 16


def _schedule(c: TrainConfig) -> np.ndarray:
    """Memoised :func:`fast_schedule` (shared by every seed of a config; read-only)."""
    key = (c.schedule, c.max_steps, c.epsilon0, c.n_train, c.eps_min)
    eps = _SCHEDULES.get(key)
    if eps is None:
        eps = fast_schedule(c)
        eps.flags.writeable = False
        _SCHEDULES[key] = eps
        while len(_SCHEDULES) > _SCHEDULES_MAX:
            _SCHEDULES.popitem(last=False)
    else:
        _SCHEDULES.move_to_end(key)
    return eps


def _draw(configs: Sequence[TrainConfig], ip: np.ndarray, pool=None) -> np.ndarray:
    """Fill the exploration columns of ``ip``; return the flat folded action draws.

    ``acts[t]`` is the random action where the reference explores at step ``t``
    (``u[t] <= eps[t]``) and -1 where it acts greedily. Each run's draws go straight into its
    slice of one preallocated array; with a thread pool the runs are drawn concurrently
    (numpy releases the GIL while filling). The numbers do not depend on either.
    """
    schedules = [_schedule(c) for c in configs]
    sizes = np.array([e.size for e in schedules], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    ip[:, K.IP_N_EPS] = sizes
    ip[:, K.IP_OFFSET] = offsets
    acts = np.zeros(max(int(sizes.sum()), 1), np.int32)

    def one(i: int) -> None:
        eps = schedules[i]
        u, a = draw_exploration(configs[i].seed, eps.size, len(configs[i].voltages))
        K.fold_draws(u, eps, a)
        acts[offsets[i]:offsets[i] + eps.size] = a

    if pool is not None:
        list(pool.map(one, range(len(configs))))
    else:
        for i in range(len(configs)):
            one(i)
    return acts


def _eval_params(configs: Sequence[TrainConfig], carts: np.ndarray) -> np.ndarray:
    """``(runs, n_eval, 6)``: alpha, beta and zero-order-hold coefficients per run and cart."""
    ev = np.zeros((len(configs), carts.shape[0], K.N_EV))
    memo: dict[tuple, tuple] = {}
    for i, c in enumerate(configs):
        for j, (a, b) in enumerate(carts):
            key = (c.integrator, c.dt, c.target, c.x_min, c.x_max, c.x0, c.v0, a, b)
            row = memo.get(key)
            if row is None:
                p = CartParams(alpha=float(a), beta=float(b), target=c.target, x_min=c.x_min,
                               x_max=c.x_max, dt=c.dt, x0=c.x0, v0=c.v0)
                check_stable(c.integrator, p)
                row = (p.alpha, p.beta, *p.zoh)
                memo[key] = row
            ev[i, j] = row
    return ev


def _progress_callback(progress, total: int):
    if progress is True:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=total, desc="training", unit="run", file=sys.stderr, delay=0.5)
        return (lambda k: bar.update(k - bar.n)), bar.close
    if callable(progress):
        return progress, (lambda: None)
    return (lambda k: None), (lambda: None)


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
) -> BatchResult:
    """Train many runs with the compiled engine, in parallel over runs.

    Every run is bit-identical to :func:`cartpos.agents.qlearning.train_reference` of its
    config. Configs may mix rewards, integrators, cart parameters, learning parameters,
    schedules, keyings and voltage sets, but must share ``samples``, ``rounds`` and ``steps``.

    Parameters
    ----------
    configs : sequence of TrainConfig
        The runs (built-in rewards only).
    keep_samples : sequence of int
        1-based samples whose round trajectories to keep (all rounds of each).
    eval_carts : array_like, optional
        ``(n_eval, 2)`` carts ``(alpha, beta)`` (1/s, m/(s^2 V)) on which to roll each run's
        greedy policy, with the run's integrator, dt, target, bounds and start.
    return_q : bool
        Also return every run's ``(q, keys)``.
    threads : int, optional
        numba threads (default: all).
    progress : bool or callable
        ``True`` for a tqdm bar on stderr, or a callable given the number of runs done.
    chunk_size : int
        Runs whose random draws are held at once (bounds memory).

    Returns
    -------
    BatchResult

    Raises
    ------
    ConfigError
        On a user reward, mismatched protocols, bad ``keep_samples``/``eval_carts``.
    """
    t_start = time.perf_counter()
    configs = list(configs)
    if not configs:
        raise ConfigError("train_batch needs at least one config")
    for c in configs:
        check_engine_config(c)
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
    _check_cache()

    n = len(configs)
    na_max = max(len(c.voltages) for c in configs)
    n_kept = len(kept)
    keep_slot = np.full(samples, -1, np.int64)
    for j, s in enumerate(kept):
        keep_slot[s - 1] = j
    n_rounds = samples * rounds
    n_eval = 0 if carts is None else carts.shape[0]
    nan = np.nan
    totals = np.zeros((n, n_rounds))
    lengths = np.zeros((n, n_rounds), np.int32)
    kpos = np.full((n, n_kept, rounds, steps + 1), nan)
    kvel = np.full((n, n_kept, rounds, steps + 1), nan)
    kvlt = np.full((n, n_kept, rounds, steps), nan)
    gpos = np.full((n, steps + 1), nan)
    gvel = np.full((n, steps + 1), nan)
    gvlt = np.full((n, steps), nan)
    grew = np.full((n, steps), nan)
    gterm = np.zeros(n, np.bool_)
    epos = np.full((n, n_eval, steps + 1), nan)
    evel = np.full((n, n_eval, steps + 1), nan)
    evlt = np.full((n, n_eval, steps), nan)
    erew = np.full((n, n_eval, steps), nan)
    eterm = np.zeros((n, n_eval), np.bool_)
    tsteps = np.zeros(n, np.int64)
    nstates = np.zeros(n, np.int64)
    q_tables: list | None = [None] * n if return_q else None

    tick, close = _progress_callback(progress, n)
    old_threads = numba.get_num_threads()
    n_threads = numba.config.NUMBA_NUM_THREADS if threads is None else \
        min(int(threads), numba.config.NUMBA_NUM_THREADS)
    pool = ThreadPoolExecutor(n_threads) if n_threads > 1 and n > 1 else None
    try:
        numba.set_num_threads(n_threads)
        for lo in range(0, n, int(chunk_size)):
            hi = min(n, lo + int(chunk_size))
            chunk = configs[lo:hi]
            ip, fp, volts = _pack(chunk, na_max)
            acts = _draw(chunk, ip, pool)
            ev = (_eval_params(chunk, carts) if carts is not None
                  else np.zeros((hi - lo, 0, K.N_EV)))
            cap = Q_ARENA_ROWS if return_q else 0
            q_out = np.zeros((hi - lo, cap, na_max))
            k_out = np.zeros((hi - lo, cap, 2), np.int64)
            out = (totals[lo:hi], lengths[lo:hi], kpos[lo:hi], kvel[lo:hi], kvlt[lo:hi],
                   gpos[lo:hi], gvel[lo:hi], gvlt[lo:hi], grew[lo:hi], gterm[lo:hi],
                   ev, epos[lo:hi], evel[lo:hi], evlt[lo:hi], erew[lo:hi], eterm[lo:hi],
                   tsteps[lo:hi], nstates[lo:hi])
            with numba.parallel_chunksize(1):
                K.batch_kernel(ip, fp, volts, acts, samples, rounds, steps, keep_slot, *out,
                               q_out, k_out, min(n_threads, hi - lo))
            if return_q:
                for j in range(hi - lo):
                    ns, na = int(nstates[lo + j]), len(chunk[j].voltages)
                    if ns <= cap:
                        q_tables[lo + j] = (q_out[j, :ns, :na].copy(), k_out[j, :ns].copy())
                    else:  # too big for the copy buffer: train it again, alone, exactly
                        q_tables[lo + j] = _single(chunk[j])[1:]
            del acts, q_out, k_out
            tick(hi)
    finally:
        numba.set_num_threads(old_threads)
        if pool is not None:
            pool.shutdown()
        close()

    curves = np.empty((n, samples))
    for i in range(n):  # the reference's own expression, row by row
        curves[i] = totals[i].reshape(samples, rounds).mean(axis=1)
    has_eval = carts is not None
    return BatchResult(
        configs=configs,
        learning_curves=curves,
        round_totals=totals,
        round_lengths=lengths,
        kept_samples=kept,
        kept_positions=kpos,
        kept_velocities=kvel,
        kept_voltages=kvlt,
        greedy_positions=gpos,
        greedy_velocities=gvel,
        greedy_voltages=gvlt,
        greedy_rewards=grew,
        greedy_terminated=gterm,
        eval_positions=epos if has_eval else None,
        eval_voltages=evlt if has_eval else None,
        eval_terminated=eterm if has_eval else None,
        total_steps=tsteps,
        n_states=nstates,
        q_tables=q_tables,
        elapsed_s=time.perf_counter() - t_start,
        eval_velocities=evel if has_eval else None,
        eval_rewards=erew if has_eval else None,
    )


def _single(config: TrainConfig):
    """Train one run on the calling thread, keeping every round; return arrays and Q."""
    check_engine_config(config)
    _check_cache()
    S, R, T = config.samples, config.rounds, config.steps
    ip, fp, volts = _pack([config], len(config.voltages))
    acts = _draw([config], ip)
    nan = np.nan
    totals = np.zeros((1, S * R))
    lengths = np.zeros((1, S * R), np.int32)
    kpos = np.full((1, S, R, T + 1), nan)
    kvel = np.full((1, S, R, T + 1), nan)
    kvlt = np.full((1, S, R, T), nan)
    gpos = np.full((1, T + 1), nan)
    gvel = np.full((1, T + 1), nan)
    gvlt = np.full((1, T), nan)
    grew = np.full((1, T), nan)
    gterm = np.zeros(1, np.bool_)
    ev = np.zeros((1, 0, K.N_EV))
    e3 = np.zeros((1, 0, T + 1))
    e2 = np.zeros((1, 0, T))
    eterm = np.zeros((1, 0), np.bool_)
    tsteps = np.zeros(1, np.int64)
    nstates = np.zeros(1, np.int64)
    keep_slot = np.arange(S, dtype=np.int64)
    q, keys = K.single_kernel(ip, fp, volts, acts, S, R, T, keep_slot, totals, lengths, kpos,
                              kvel, kvlt, gpos, gvel, gvlt, grew, gterm, ev, e3, e3.copy(),
                              e2, e2.copy(), eterm, tsteps, nstates)
    arrays = dict(totals=totals[0], lengths=lengths[0], kpos=kpos[0], kvel=kvel[0],
                  kvlt=kvlt[0], gpos=gpos[0], gvel=gvel[0], gvlt=gvlt[0], grew=grew[0],
                  gterm=bool(gterm[0]), total_steps=int(tsteps[0]))
    return arrays, q, keys


def train_fast(config: TrainConfig) -> TrainResult:
    """Train one run with the compiled engine: bit-identical to ``train_reference(config)``.

    Raises
    ------
    ConfigError
        If the reward is not built in (``reward_code(config.reward) < 0``).
    """
    arrays, q, keys = _single(config)
    S, R, T = config.samples, config.rounds, config.steps
    totals = arrays["totals"]
    n = int(np.count_nonzero(~np.isnan(arrays["gvlt"])))
    greedy = Rollout(
        positions=arrays["gpos"][:n + 1].copy(),
        velocities=arrays["gvel"][:n + 1].copy(),
        voltages=arrays["gvlt"][:n].copy(),
        rewards=arrays["grew"][:n].copy(),
        terminated=arrays["gterm"],
        dt=config.cart.dt,
    )
    return TrainResult(
        config=config,
        learning_curve=totals.reshape(S, R).mean(axis=1),
        round_totals=totals,
        round_lengths=arrays["lengths"],
        positions=arrays["kpos"].reshape(S * R, T + 1),
        velocities=arrays["kvel"].reshape(S * R, T + 1),
        voltages=arrays["kvlt"].reshape(S * R, T),
        q=q,
        keys=keys,
        greedy=greedy,
        total_steps=arrays["total_steps"],
    )


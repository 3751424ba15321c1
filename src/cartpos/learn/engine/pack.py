"""Packing configs into the kernels' arrays: parameters, rewards, randomness, outputs.

Randomness is drawn here, outside the kernels, one chunk of runs at a time, so memory stays
bounded by the chunk size whatever the number of runs: the reference's schedule
(:func:`cartpos.learn.qlearning.exploration_schedule`) and the reference's numbers
(:func:`~cartpos.learn.qlearning.draw_exploration`), drawn by the compiled
:func:`cartpos.learn.engine.draws.draw_folded` and folded into one ``int32`` per exploration
step: the random action where the reference explores (``u[t] <= eps[t]``), else -1.

Every kernel argument is built by the functions of this module, for real calls and for
:func:`cartpos.learn.engine.compile.ensure_compiled` alike, so the kernels always see the types they
were compiled (and cached) for.
"""

from __future__ import annotations

import struct
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from cartpos.core.dynamics import CART_FIELDS, CartParams, check_stable, integrator_code
from cartpos.core.schedules import epsilon_schedule
from cartpos.infra.pages import mapped_full, mapped_zeros
from cartpos.learn.engine import kernels as K
from cartpos.learn.engine.draws import draw_folded, exploration_words
from cartpos.learn.qlearning import exploration_schedule, tie_key
from cartpos.learn.train_config import TrainConfig, variant_codes
from cartpos.rewards import Program, reward_code, reward_kind, reward_program
from cartpos.rewards.potential import potential_program
from cartpos.rewards.program import HEADER, N_ARGS

REFERENCE = -1
"""Reward code of a :class:`RewardPlan` that the compiled engine cannot run."""


@dataclass(frozen=True)
class RewardPlan:
    """How the compiled engine scores one reward.

    Attributes
    ----------
    code : int
        0-2 built-in, :data:`~cartpos.learn.engine.kernels.REWARD_PROGRAM`,
        :data:`~cartpos.learn.engine.kernels.REWARD_FUNCTION`, or :data:`REFERENCE`.
    program : Program or None
        The expression's program.
    ufn : object or None
        The user function's numba ``cfunc``.
    reason : str
        Why the reward needs the reference engine (``code == REFERENCE``).
    """

    code: int
    program: Program | None = None
    ufn: object | None = None
    reason: str = ""


def reward_plan(reward: str) -> RewardPlan:
    """The :class:`RewardPlan` of a reward spec (compiling a user function if need be)."""
    kind = reward_kind(reward)
    if kind == "builtin":
        return RewardPlan(reward_code(reward))
    if kind == "expression":
        return RewardPlan(K.REWARD_PROGRAM, program=reward_program(reward))
    from cartpos.learn.engine.user_cfunc import compiled_reward

    ufn, reason = compiled_reward(reward)
    if ufn is None:
        return RewardPlan(REFERENCE, reason=reason)
    return RewardPlan(K.REWARD_FUNCTION, ufn=ufn)


def pack(configs: Sequence[TrainConfig], plans: dict[str, RewardPlan],
         na_max: int) -> tuple:
    """``ip, fp, volts, progs, images`` of a chunk (see :mod:`cartpos.learn.engine.kernels`).

    A chunk's rewards are all expressions (``progs`` an array) or none (``progs`` None).
    """
    n = len(configs)
    ip = np.zeros((n, K.N_IP), np.int64)
    fp = np.zeros((n, K.N_FP), np.float64)
    volts = np.zeros((n, na_max), np.float64)
    programs = [plans[c.reward].program for c in configs]
    has = [p is not None for p in programs]
    assert all(has) or not any(has), "a chunk mixes expressions and other rewards"
    width = max([HEADER] + [len(p.code) for p in programs if p is not None])
    regs = max([N_ARGS] + [len(p.image) for p in programs if p is not None])
    progs = np.zeros((n, width), np.int64)
    images = np.zeros((n, regs), np.float64)
    # the chunk's runs mostly share all but their seed: each distinct row is made once (the
    # floats keyed by their bytes, so -0.0 and 0.0 stay apart)
    rows: dict[tuple, tuple] = {}
    for i, c in enumerate(configs):
        key = (c.integrator, c.reward, c.state, c.observation, len(c.voltages),
               struct.pack("10d", c.lr, c.gamma, *(getattr(c, f) for f in CART_FIELDS)))
        row = rows.get(key)
        if row is None:
            kg = c.keying
            p = c.cart
            xv, xV, vv, vV = p.zoh
            row = rows[key] = (
                (integrator_code(c.integrator), plans[c.reward].code, kg.code,
                 int(kg.use_velocity), len(c.voltages)),
                (p.dt, p.alpha, p.beta, p.target, p.x_min, p.x_max, p.x0, p.v0, xv, xV, vv,
                 vV, c.lr, c.gamma, kg.width if kg.kind != "exact" else 1.0,
                 kg.vwidth if kg.kind != "exact" else 1.0))
        ip[i, :K.IP_N_ACTIONS + 1] = row[0]
        fp[i] = row[1]
        volts[i, :len(c.voltages)] = c.voltages
        prog = programs[i]
        if prog is not None:
            progs[i, :len(prog.code)] = prog.code
            images[i, :len(prog.image)] = prog.image
    return ip, fp, volts, (progs if any(has) else None), images


def pack_potentials(configs: Sequence[TrainConfig]) -> tuple[np.ndarray | None, np.ndarray]:
    """``pprogs, pimages``: the runs' shaping potentials (see :mod:`cartpos.learn.engine.kernels`).

    A chunk's runs all have a potential (``pprogs`` an array) or none (``pprogs`` None).
    """
    has = [bool(c.potential) for c in configs]
    assert all(has) or not any(has), "a chunk mixes shaped and unshaped runs"
    if not any(has):
        return None, np.zeros((len(configs), N_ARGS), np.float64)
    programs = [potential_program(c.potential) for c in configs]
    pprogs = np.zeros((len(configs), max(len(p.code) for p in programs)), np.int64)
    pimages = np.zeros((len(configs), max(len(p.image) for p in programs)), np.float64)
    for i, prog in enumerate(programs):
        pprogs[i, :len(prog.code)] = prog.code
        pimages[i, :len(prog.image)] = prog.image
    return pprogs, pimages


def positive_schedule(c: TrainConfig) -> np.ndarray:
    """``exploration_schedule(c)``, evaluated only over the steps that can be positive.

    The ``lin`` and ``linear`` schedules are 0 from ``t = n_train`` on and every entry is
    computed on its own, so evaluating ``min(max_steps, n_train + 1)`` steps and trimming as
    :func:`~cartpos.learn.qlearning.exploration_schedule` does gives the same array.
    """
    if c.schedule in ("lin", "linear") and c.eps_clock == "step":
        n = min(c.max_steps, c.n_train + 1)
        eps = epsilon_schedule(c.schedule, n, eps0=c.epsilon0, n_train=c.n_train,
                               eps_min=c.eps_min)
        positive = np.flatnonzero(eps > 0.0)
        m = int(positive[-1]) + 1 if positive.size else 0
        return np.ascontiguousarray(eps[:m])
    return exploration_schedule(c)


_SCHEDULES: OrderedDict[tuple, np.ndarray] = OrderedDict()
_SCHEDULES_MAX = 16


def schedule(c: TrainConfig) -> np.ndarray:
    """Memoised :func:`positive_schedule` (shared by every seed of a config; read-only)."""
    key = (c.schedule, c.max_steps, c.epsilon0, c.n_train, c.eps_min)
    if c.eps_clock != "step":
        key += (c.eps_clock, c.samples, c.rounds, c.steps)
    eps = _SCHEDULES.get(key)
    if eps is None:
        eps = positive_schedule(c)
        eps.flags.writeable = False
        _SCHEDULES[key] = eps
        while len(_SCHEDULES) > _SCHEDULES_MAX:
            _SCHEDULES.popitem(last=False)
    else:
        _SCHEDULES.move_to_end(key)
    return eps


def variant_key(c: TrainConfig) -> tuple:
    """The kernels' variant switches of ``c`` (``q_init``, ``variant_codes``).

    The codes are :func:`cartpos.learn.train_config.variant_codes`.

    One kernel call takes one value of each (runtime scalars), so a batch is split by it.
    """
    return (*variant_codes(c), c.q_init)


def has_variants(c: TrainConfig) -> bool:
    """Whether ``c`` sets any variant switch (else the kernels' paper-text specialisation)."""
    key = variant_key(c)
    return any(key[:-1]) or float(key[-1]) != 0.0


def variant_args(configs: Sequence[TrainConfig]) -> tuple:
    """The trailing kernel arguments of a chunk sharing one :func:`variant_key`.

    ``ties, left, leave_boot, cut_term, clock, before`` (int), ``q0`` (float) and the runs'
    tie keys (``uint64``, :func:`cartpos.learn.qlearning.tie_key`; 0 unless ties are random).
    The tie keys are None for the paper's text (every switch 0): the kernels' specialisation
    for it holds the training loop without the switches, and is the only one a user of the
    paper's variant compiles.
    """
    key = variant_key(configs[0])
    assert all(variant_key(c) == key for c in configs), "a chunk mixes variants"
    codes = tuple(int(k) for k in key[:-1])
    if not has_variants(configs[0]):
        return (*codes, 0.0, None)
    keys = np.zeros(len(configs), np.uint64)
    if codes[0] == 2:
        keys[:] = [tie_key(c.seed) for c in configs]
    return (*codes, float(key[-1]), keys)


def draw(configs: Sequence[TrainConfig], ip: np.ndarray, pool=None,
         buffer: np.ndarray | None = None) -> np.ndarray:
    """Fill the exploration columns of ``ip``; return the flat folded action draws.

    ``acts[t]`` is the random action where the reference explores at step ``t``
    (``u[t] <= eps[t]``) and -1 where it acts greedily. Each run's draws go straight into its
    slice of one array: the start of ``buffer`` (``int32``) if it is large enough, else a
    fresh one; with a thread pool the runs are drawn concurrently (the compiled draws release
    the GIL). The numbers do not depend on any of these.
    """
    schedules = [schedule(c) for c in configs]
    sizes = np.array([e.size for e in schedules], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    ip[:, K.IP_N_EPS] = sizes
    ip[:, K.IP_OFFSET] = offsets
    total = max(int(sizes.sum()), 1)
    if buffer is not None and buffer.size >= total:
        acts = buffer[:total]
    else:
        acts = mapped_zeros(total, np.int32)

    words = exploration_words([c.seed for c in configs])

    def one(i: int) -> None:
        eps = schedules[i]
        draw_folded(words[i], eps, len(configs[i].voltages),
                    acts[offsets[i]:offsets[i] + eps.size])

    if pool is not None:
        list(pool.map(one, range(len(configs))))
    else:
        for i in range(len(configs)):
            one(i)
    return acts


def eval_params(configs: Sequence[TrainConfig], carts: np.ndarray | None) -> np.ndarray:
    """``(runs, n_eval, 6)``: alpha, beta and zero-order-hold coefficients per run and cart."""
    n_eval = 0 if carts is None else carts.shape[0]
    ev = np.zeros((len(configs), n_eval, K.N_EV))
    memo: dict[tuple, tuple] = {}
    for i, c in enumerate(configs):
        for j in range(n_eval):
            a, b = carts[j]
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


@dataclass
class Outputs:
    """Per-run output arrays of the kernels, in their argument order (NaN-padded).

    Shapes use ``n`` runs, ``m`` kept samples, ``R`` rounds per sample, ``T`` steps, ``E``
    eval carts and ``S`` samples; see :class:`~cartpos.learn.engine.batch.BatchResult` for units.
    """

    totals: np.ndarray  # (n, S R)
    lengths: np.ndarray  # (n, S R) int32
    kpos: np.ndarray  # (n, m, R, T + 1)
    kvel: np.ndarray
    kvlt: np.ndarray  # (n, m, R, T)
    gpos: np.ndarray  # (n, T + 1)
    gvel: np.ndarray
    gvlt: np.ndarray  # (n, T)
    grew: np.ndarray
    gterm: np.ndarray  # (n,) bool
    epos: np.ndarray  # (n, E, T + 1)
    evel: np.ndarray
    evlt: np.ndarray  # (n, E, T)
    erew: np.ndarray
    eterm: np.ndarray  # (n, E) bool
    tsteps: np.ndarray  # (n,) int64
    nstates: np.ndarray  # (n,) int64
    errs: np.ndarray  # (n, N_ERR) int64
    errv: np.ndarray  # (n, N_ERRV)

    @classmethod
    def empty(cls, n: int, samples: int, rounds: int, steps: int, n_kept: int,
              n_eval: int) -> Outputs:
        """Fresh arrays for ``n`` runs (NaN where a trajectory may end early).

        Large ones in mappings of their own (:mod:`cartpos.infra.pages`): the kernels write
        them once, and fresh memory under NumPy's huge-page advice can stall its first touch.
        """
        nan = np.nan
        return cls(
            totals=mapped_zeros((n, samples * rounds)),
            lengths=mapped_zeros((n, samples * rounds), np.int32),
            kpos=mapped_full((n, n_kept, rounds, steps + 1), nan),
            kvel=mapped_full((n, n_kept, rounds, steps + 1), nan),
            kvlt=mapped_full((n, n_kept, rounds, steps), nan),
            gpos=mapped_full((n, steps + 1), nan),
            gvel=mapped_full((n, steps + 1), nan),
            gvlt=mapped_full((n, steps), nan),
            grew=mapped_full((n, steps), nan),
            gterm=mapped_zeros(n, np.bool_),
            epos=mapped_full((n, n_eval, steps + 1), nan),
            evel=mapped_full((n, n_eval, steps + 1), nan),
            evlt=mapped_full((n, n_eval, steps), nan),
            erew=mapped_full((n, n_eval, steps), nan),
            eterm=mapped_zeros((n, n_eval), np.bool_),
            tsteps=mapped_zeros(n, np.int64),
            nstates=mapped_zeros(n, np.int64),
            errs=mapped_zeros((n, K.N_ERR), np.int64),
            errv=mapped_zeros((n, K.N_ERRV)),
        )

    def kernel_args(self, ev: np.ndarray) -> tuple[np.ndarray, ...]:
        """The output arguments of the kernels, with the eval-cart parameters ``ev``."""
        return (self.totals, self.lengths, self.kpos, self.kvel, self.kvlt, self.gpos,
                self.gvel, self.gvlt, self.grew, self.gterm, ev, self.epos, self.evel,
                self.evlt, self.erew, self.eterm, self.tsteps, self.nstates, self.errs,
                self.errv)

    def rows(self, lo: int, hi: int) -> Outputs:
        """Views of rows ``lo .. hi - 1``: a kernel writing them fills these arrays in place."""
        return Outputs(**{f.name: getattr(self, f.name)[lo:hi] for f in fields(self)})

    def put(self, idx: np.ndarray, part: Outputs) -> None:
        """Copy the runs of ``part`` into rows ``idx`` of these arrays."""
        for f in fields(self):
            getattr(self, f.name)[idx] = getattr(part, f.name)

"""The compiled Q-learning kernels (numba, ``cache=True``, no fastmath).

One run (an iteration of :func:`batch_kernel`) is the reference loop of
:func:`cartpos.learn.qlearning.train_reference` transcribed operation for operation, with the
``dict`` of seen states replaced by an open-addressing hash table over the ``int64`` key
pairs. Rows are numbered in first-visit order, so the Q-table, its keys and every trajectory
match the reference to the bit. :func:`batch_kernel` is one worker of many running in parallel
(threads, without the GIL, each training every ``workers``-th run in a workspace it reuses);
called for one run, it returns that run's whole Q-table.

Where every state a run can store is known to be one of a few cells of the track (binned or
rounded positions, and ``paper-code``'s integer positions: :mod:`cartpos.learn.engine.dense`),
the kernels' dense table (a run with ``dcells`` > 0 cells) takes the hash table's slot of a
state straight from its cell, with no hash and no probe; the rows, their numbering and the
stored keys are the hash table's, so the outputs are the same bits. The switch is read at run
time (one branch a step, the same way every step), so one compiled specialisation serves both
tables and a command whose runs use both compiles once.

Hot-path choices (each measured): rows are contiguous in one flat ``q``; each row's largest
entry and its lowest index are cached (``rmax``/``rarg``, kept exact, rescanned only when the
greedy entry decreases), so neither the greedy action nor ``max_a' Q(s', a')`` scans a row;
the hash probe (Fibonacci hashing, linear probing, load <= 1/2) is inlined; storage is grown
only between rounds (a round adds at most ``steps + 1`` rows), so a round runs on fixed arrays
with no allocation or reference counting; workspaces are reused across runs, so no run pays
page faults for fresh memory.

First-compile choices (measured with ``benchmarks/bench_compile.py``): every function here
that only compiled code calls is compiled with numba's ``no_cpython_wrapper``, as are the
helpers :func:`~cartpos.learn.engine.jitted.jit_same` compiles. The wrapper that lets Python
call a function unboxes each of its arguments (dozens of arrays for :func:`play_rounds`) and
is compiled for nothing when only compiled code calls it. Each copy numba inlines
(``inline='always'``) is compiled again, so :func:`dense_slot` and :func:`dense_row` are
plain calls (measured: the same training speed, less compile). The functions Python calls
(:func:`batch_kernel`, and the tie and argmax twins the tests call)
keep their wrapper.

Rewards: codes 0-2 are the built-ins (:func:`cartpos.rewards.reward_value`), code
:data:`REWARD_FUNCTION` calls ``ufn``, a first-class function ``float64(float64 x 7)`` (a
numba ``cfunc`` of the user's reward; one per kernel call) (:func:`score`). Expression
programs (code :data:`REWARD_PROGRAM`) run in the kernels' second specialisation, the one
whose ``progs`` is an array rather than None: the compiled
:func:`cartpos.rewards.program.run_prologue` once per run and
:func:`~cartpos.rewards.program.run_body` once per transition. numba prunes the branch
``progs is None`` when it compiles, so the built-ins' hot loop holds no program code (which
would cost them about 30 % of their speed) and a chunk is either all programs or none. So no
reward, expression or user function, changes the kernels' types: each specialisation is
compiled once and cached. The program's registers ``regs`` belong to the worker;
:func:`batch_kernel` loads each run's.

Checks (:mod:`cartpos.learn.finite_checks`): a step whose state, reward, round total or Q-value is
not finite, or whose bin key to be stored is out of range, ends the run; ``errs[i]`` gets
``kind, phase, round, step`` and ``errv[i]`` the transition ``x, v, V, x_next, v_next`` and
the failing value.

Packed inputs (one row per run; see :mod:`cartpos.learn.engine.batch` for how they are filled)
---------------------------------------------------------------------------------------
``ip`` (int64): integrator code, reward code, keying code (0 exact, 1 bins, 2 rounded),
use-velocity flag, action count,
number of exploration steps ``n_eps``, offset of the run's actions in ``acts``.
``fp`` (float64): dt, alpha, beta, target, x_min, x_max, x0, v0, the four zero-order-hold
coefficients, lr, gamma, bin widths (position, velocity).
``acts`` (int32): for every global step ``t < n_eps``, the random action if the run explores
at ``t`` (``u[t] <= eps[t]``), else -1 (greedy).
``progs`` (int64) and ``images`` (float64): the run's reward program and its initial registers
(:class:`cartpos.rewards.Program`), zero-padded; ``progs`` is None for a chunk without
programs.
``pprogs`` and ``pimages`` (after ``errv``, before the variant switches): the same for the
runs' shaping potentials (:mod:`cartpos.rewards.potential`); ``pprogs`` is None for a chunk
of unshaped runs, and numba prunes the shaping from that specialisation. With one, the
Q-update learns from :func:`~cartpos.rewards.potential.shaped_reward` (``Phi = 0`` off the
track) while the totals keep the base reward.
"""

from __future__ import annotations

import math

import numpy as np
from numba import cfunc, njit
from numba.core import types as nbtypes

from cartpos.core.dynamics import Track
from cartpos.core.keying import KEY_OVERFLOW
from cartpos.learn import finite_checks as _checks
from cartpos.learn import greedy
from cartpos.learn.engine.jitted import (
    jit_same,
    reward_value,
    run_body,
    run_prologue,
    shaped_reward,
    state_key,
    transition,
)

# columns of the int parameter rows
IP_INTEGRATOR, IP_REWARD, IP_KEYING, IP_USE_V, IP_N_ACTIONS, IP_N_EPS, IP_OFFSET = range(7)
N_IP = 7
# columns of the float parameter rows
(FP_DT, FP_ALPHA, FP_BETA, FP_TARGET, FP_XMIN, FP_XMAX, FP_X0, FP_V0, FP_XV, FP_XVV, FP_VV,
 FP_VVV, FP_LR, FP_GAMMA, FP_WIDTH, FP_VWIDTH) = range(16)
N_FP = 16
# columns of the eval-cart rows: alpha, beta and their zero-order-hold coefficients
N_EV = 6

_INIT_ROWS = 64  # rows of a fresh workspace (at least 2 (steps + 1))
_INIT_LOG2 = 7  # log2 of its hash slots (at least twice the rows: load <= 1/2)

REWARD_PROGRAM = 3
"""Reward code of an expression program."""
REWARD_FUNCTION = 4
"""Reward code of a user function called through ``ufn``."""
N_ERR = 4
"""Columns of ``errs``: kind, phase, round, step."""
N_ERRV = 6
"""Columns of ``errv``: x, v, V, x_next, v_next, value."""

# The check codes as int64 scalars, not Python ints: numba types an int global (or an int
# constant argument) as a literal and compiles a callee once per literal it is passed (the
# kernels once compiled record_error 28 times and the run's loop twice); int64 ones share one.
EVAL, GREEDY, KEY, POTENTIAL, QVALUE, REWARD, SHAPED, STATE, TOTAL, TRAINING = (
    np.int64(getattr(_checks, n)) for n in
    ("EVAL", "GREEDY", "KEY", "POTENTIAL", "QVALUE", "REWARD", "SHAPED", "STATE", "TOTAL",
     "TRAINING"))
_ZERO = np.int64(0)
_EMPTY = np.int64(-1)  # an empty hash slot
DENSE_MISS = np.int64(-1)
"""The kind ``errs[i, 0]`` of a run whose state to be stored had no cell of its dense table
(:mod:`cartpos.learn.engine.dense`): not an error of the run; its chunk is trained again on
the hash table."""

NO_DENSE = np.zeros((0, 2), np.int64)
"""The kernels' ``dense`` argument of a chunk on the hash table (no rows)."""

_KEY_OVERFLOW = np.int64(KEY_OVERFLOW)
_INT_EXACT = 2.0 ** 52  # floats below it in magnitude: floor gives an exact int64
_ix = np.uint64
"""An index known to be >= 0, as ``uint64``: numba then emits no negative-index wraparound
(a shift, a mask and a reload of the array's length per access) in the run's loop."""

REWARD_SIGNATURE = nbtypes.float64(*([nbtypes.float64] * 7))
"""Type of ``ufn``: ``float64(x, v, V, x_next, v_next, r, dt)``."""


@cfunc(REWARD_SIGNATURE, cache=True)
def no_function(x, v, V, x_next, v_next, r, dt):
    """The ``ufn`` of a kernel call without user functions (never called)."""
    return math.nan


@njit(cache=True, inline='always')
def score(rcode, ufn, x, v, V, x_next, v_next, r, dt):
    """Reward of a transition: built-in ``rcode`` 0-2, else ``ufn``."""
    if rcode < REWARD_PROGRAM:
        return reward_value(rcode, x_next, r)
    return ufn(x, v, V, x_next, v_next, r, dt)


@njit(cache=True, no_cpython_wrapper=True)
def record_error(errs, errv, i, kind, phase, rnd, step, x, v, V, x_next, v_next, value):
    """Note the first failed check of run ``i`` (see the module notes)."""
    errs[i, 0] = kind
    errs[i, 1] = phase
    errs[i, 2] = rnd
    errs[i, 3] = step
    errv[i, 0] = x
    errv[i, 1] = v
    errv[i, 2] = V
    errv[i, 3] = x_next
    errv[i, 4] = v_next
    errv[i, 5] = value


@njit(cache=True, inline='always')
def checked_step(trk, x, v, V, errs, errv, i, phase, rnd, step):
    """The cart's transition from ``(x, v)`` under ``V`` and its state check: ``(x', v', off, ok)``.

    :func:`~cartpos.core.dynamics.transition` on the :class:`~cartpos.core.dynamics.Track`
    ``trk``; a non-finite ``x'`` or ``v'`` is recorded as a ``STATE`` failure of run ``i``
    (``phase``, round ``rnd``, step ``step``) and ``ok`` is False. The one "transition, finite
    check, record" of the training loop and the greedy rollout (inlined in both).
    """
    x1, v1, out = transition(trk, x, v, V)
    if math.isfinite(x1) and math.isfinite(v1):
        return x1, v1, out, True
    record_error(errs, errv, i, STATE, phase, rnd, step, x, v, V, x1, v1, 0.0)
    return x1, v1, out, False


@njit(cache=True, inline='always')
def step_reward(rcode, ufn, progs, regs, target, dt, xb, vb, V, x, v, tkeys, left, i):
    """The reward of the step ``(xb, vb) -V-> (x, v)`` of run ``i``.

    The built-in reward ``rcode`` or user function ``ufn`` (:func:`score`), or run ``i``'s
    expression ``progs[i]`` (registers ``regs``), of the state reached, or of the state left
    with the variant switch ``left`` (read only behind ``tkeys is not None``, see
    :func:`play_rounds`). The one reward of the training loop and the greedy rollout (inlined
    in both; each checks it is finite).
    """
    xr = x
    vr = v
    if tkeys is not None and left:
        xr = xb
        vr = vb
    if progs is None:
        return score(rcode, ufn, xb, vb, V, xr, vr, target, dt)
    return run_body(progs[i], regs, xb, vb, V, xr, vr)


@njit(cache=True, inline='always')
def find_slot(ht, keys, use_v, shift, k1, k2):
    """Slot of key ``(k1, k2)`` in the table, or of the empty slot where it would go.

    Slot ``j`` holds ``ht[2 j] = k1`` and ``ht[2 j + 1] =`` its row (-1: empty), one 16-byte
    pair, so a probe touches one cache line; ``k2`` (0 unless the velocity is keyed) is
    checked against the row's stored key.
    """
    h = (np.uint64(k1) ^ (np.uint64(k2) * np.uint64(0xC2B2AE3D27D4EB4F))) \
        * np.uint64(0x9E3779B97F4A7C15)
    j = np.int64(h >> np.uint64(shift))
    mask = ht.size // 2 - 1
    while True:
        r = ht[2 * j + 1]
        if r < 0 or (ht[2 * j] == k1 and (not use_v or keys[2 * r + 1] == k2)):
            return j
        j = (j + 1) & mask


@njit(cache=True, no_cpython_wrapper=True)
def insert_key(k1, k2, ns, keys, rslot, ht, use_v, shift):
    """Give key ``(k1, k2)`` row ``ns`` (capacity must already suffice)."""
    keys[2 * ns + 1] = k2
    j = find_slot(ht, keys, use_v, shift, k1, k2)
    ht[2 * j] = k1
    ht[2 * j + 1] = ns
    keys[2 * ns] = k1
    keys[2 * ns + 1] = k2
    rslot[ns] = j


@njit(cache=True, inline='always')
def row_of_key(k1, k2, ns, keys, rslot, ht, use_v, shift):
    """Row of key ``(k1, k2)``, giving it row ``ns`` if it is new: the reference's ``row_of``.

    Returns ``(row, ns')`` with ``ns'`` the row count after the lookup.
    """
    row = ht[2 * find_slot(ht, keys, use_v, shift, k1, k2) + 1]
    if row >= 0:
        return row, ns
    insert_key(k1, k2, ns, keys, rslot, ht, use_v, shift)
    return ns, ns + 1


@njit(cache=True, no_cpython_wrapper=True)
def dense_slot(kcode, x, k1, base, cells):
    """Slot (cell) of a state in the dense table, or -1 if it has none.

    Bins and rounded keys: ``k1 - base``; exact keys (integer positions): ``x - base``.
    """
    if kcode == 0:
        c = math.floor(x) if abs(x) < _INT_EXACT else base - 1
        if c != x:
            return _EMPTY
    else:
        c = k1
    j = c - base
    if j < 0 or j >= cells:
        return _EMPTY
    return j


@njit(cache=True, no_cpython_wrapper=True)
def dense_row(j, k1, k2, ns, keys, rslot, ht):
    """Row of the state in cell ``j`` (>= 0) of the dense table, giving it row ``ns`` if new.

    The dense table uses the hash table's slots, slot ``j`` for cell ``j`` (key and row), so
    the rest of the workspace (``rslot``, clearing) is the hash table's. Returns
    ``(row, ns')``.
    """
    row = ht[_ix(2 * j + 1)]
    if row >= 0:
        return row, ns
    ht[_ix(2 * j)] = k1
    ht[_ix(2 * j + 1)] = ns
    keys[2 * ns] = k1
    keys[2 * ns + 1] = k2
    rslot[ns] = j
    return ns, ns + 1


@njit(cache=True, no_cpython_wrapper=True)
def zeros(n):
    """``numpy.zeros(n)`` of ``float64``.

    The kernels allocate only with ``numpy.empty``, so a first compile does not also compile
    numba's ``zeros`` and ``full`` for each type (about 0.8 CPU-s).
    """
    a = np.empty(n)
    for j in range(n):
        a[j] = 0.0
    return a


@njit(cache=True, no_cpython_wrapper=True)
def filled(n, value):
    """``numpy.full(n, value, numpy.int64)`` (see :func:`zeros`)."""
    a = np.empty(n, np.int64)
    for j in range(n):
        a[j] = value
    return a


@njit(cache=True, no_cpython_wrapper=True)
def new_workspace(rows):
    """Empty storage for ``rows`` states: ``q`` (11 actions), keys, row caches, hash table."""
    size = 2 ** _INIT_LOG2
    shift = np.int64(64 - _INIT_LOG2)
    while size < 2 * rows:
        size *= 2
        shift -= 1
    return (zeros(rows * 11), np.empty(2 * rows, np.int64), zeros(rows), filled(rows, _ZERO),
            np.empty(rows, np.int64), filled(2 * size, _EMPTY),
            shift)


@njit(cache=True, no_cpython_wrapper=True)
def grow_rows(q, keys, rmax, rarg, rslot, ns, na, rows):
    """Return ``q, keys, rmax, rarg, rslot`` with room for ``rows`` rows of ``na`` actions."""
    # element loops, not slice assignments: those compile numba's shape-mismatch error
    # formatting (about 3 s of the first compile) for copies whose shapes always agree
    if rows > rarg.size:
        keys2 = np.empty(2 * rows, np.int64)
        rmax2 = zeros(rows)
        rarg2 = filled(rows, _ZERO)
        rslot2 = np.empty(rows, np.int64)
        for r in range(ns):
            keys2[2 * r] = keys[2 * r]
            keys2[2 * r + 1] = keys[2 * r + 1]
            rmax2[r] = rmax[r]
            rarg2[r] = rarg[r]
            rslot2[r] = rslot[r]
        keys, rmax, rarg, rslot = keys2, rmax2, rarg2, rslot2
    if rows * na > q.size:
        q2 = zeros(rows * na)
        for j in range(ns * na):
            q2[j] = q[j]
        q = q2
    return q, keys, rmax, rarg, rslot


@njit(cache=True, no_cpython_wrapper=True)
def grow_table(keys, rslot, ns, ht, use_v, shift):
    """Return ``ht, shift`` with twice the slots, every row re-inserted."""
    ht = filled(2 * ht.size, _EMPTY)
    shift -= 1
    for r in range(ns):
        insert_key(keys[2 * r], keys[2 * r + 1], r, keys, rslot, ht, use_v, shift)
    return ht, shift


@njit(cache=True, no_cpython_wrapper=True)
def clear_workspace(q, rmax, rarg, rslot, ht, ns, na):
    """Zero the ``ns`` rows a run used and empty their hash slots, for the next run."""
    q[:ns * na] = 0.0
    rmax[:ns] = 0.0
    rarg[:ns] = 0
    for r in range(ns):
        ht[2 * rslot[r] + 1] = -1


row_argmax = jit_same(greedy.row_argmax)
"""Compiled :func:`cartpos.learn.greedy.row_argmax` (inlined)."""

mix64 = jit_same(greedy.mix64)
"""Compiled :func:`cartpos.learn.greedy.mix64` (inlined)."""

tie_pick = jit_same(greedy.tie_pick)
"""Compiled :func:`cartpos.learn.greedy.tie_pick`."""


@njit(cache=True, no_cpython_wrapper=True)
def fill_row(q, rmax, s, na, q0):
    """Start row ``s`` at ``q0`` (its cached maximum too; the argmax cache stays 0)."""
    for j in range(na):
        q[s * na + j] = q0
    rmax[s] = q0


@njit(cache=True, no_cpython_wrapper=True)
def enter_state(q, keys, rmax, rslot, ht, shift, ns, na, kcode, use_v, x, v, x_min, width,
                vwidth, q0, dbase, dcells):
    """Row of state ``(x, v)``, giving it row ``ns`` (at ``q0``) if it is new; ``(row, ns')``.

    A call, not inlined: it runs once a round (the start state), and each inlined copy of the
    key and hash code costs first-compile time. With ``dcells`` > 0 the dense table's
    cells ``dbase ..`` (``dcells`` of them); row -1 if the state has no cell.
    """
    k1, k2 = state_key(kcode, use_v, x, v, x_min, width, vwidth)
    if dcells == 0:
        s, ns1 = row_of_key(k1, k2, ns, keys, rslot, ht, use_v, shift)
    else:
        j = dense_slot(kcode, x, k1, dbase, dcells)
        if j < 0:
            return _EMPTY, ns
        s, ns1 = dense_row(j, k1, k2, ns, keys, rslot, ht)
    if ns1 != ns and q0 != 0.0:
        fill_row(q, rmax, s, na, q0)
    return s, ns1


@njit(cache=True, no_cpython_wrapper=True)
def greedy_rollout(q, na, keys, ht, shift, volts, trk, rcode, progs, regs, ufn, kcode, use_v,
                   steps, target, x0, v0, width, vwidth, pos, vel, vlt, rew, i, phase, errs,
                   errv, ties, left, before, tkeys, cbase, dbase, dcells):
    """Roll the greedy policy (unseen state: action 0; nothing inserted); True if it left.

    ``trk`` is the cart's :class:`~cartpos.core.dynamics.Track` (its
    :func:`~cartpos.core.dynamics.transition`). A failed check is recorded in
    ``errs[i]``/``errv[i]`` with ``phase`` (and False returned). The variant switches
    (``ties``, ``left``, ``before``, see :func:`play_rounds`) apply as in training, pruned
    with ``tkeys`` None; the random tie draw of step ``k`` uses ``tkeys[i]`` and the counter
    ``cbase + k``. With ``dcells`` > 0 states are looked up in the dense table
    (:func:`dense_slot`; a state without a cell is unseen).
    """
    dt = trk.dt
    x_min = trk.x_min
    x = x0
    v = v0
    pos[0] = x
    vel[0] = v
    for k in range(steps):
        k1, k2 = state_key(kcode, use_v, x, v, x_min, width, vwidth)
        if dcells == 0:
            row = ht[2 * find_slot(ht, keys, use_v, shift, k1, k2) + 1]
        else:
            j = dense_slot(kcode, x, k1, dbase, dcells)
            row = ht[2 * j + 1] if j >= 0 else _EMPTY
        if tkeys is not None and ties != 0:
            a = tie_pick(q, row * na if row >= 0 else -1, na, ties, tkeys[i], cbase + k)
        else:
            a = 0 if row < 0 else row_argmax(q, row * na, na)
        V = volts[a]
        xb = x
        vb = v
        x, v, out, ok = checked_step(trk, xb, vb, V, errs, errv, i, phase, _ZERO, k + 1)
        if not ok:
            return False
        if tkeys is not None and before and out:
            rt = 0.0
        else:
            rt = step_reward(rcode, ufn, progs, regs, target, dt, xb, vb, V, x, v, tkeys, left, i)
        if not math.isfinite(rt):
            record_error(errs, errv, i, REWARD, phase, _ZERO, k + 1, xb, vb, V, x, v, rt)
            return False
        pos[k + 1] = x
        vel[k + 1] = v
        vlt[k] = V
        rew[k] = rt
        if out:
            return True
    return False


@njit(cache=True, no_cpython_wrapper=True)
def play_rounds(q, keys, rmax, rarg, rslot, ht, shift, ns, na, acts, off, n_eps, t, rnd,
                n_rounds, rounds, vrow, trk, rcode, progs, regs, ufn, kcode, use_v, steps,
                target, x0, v0, lr, gamma, width, vwidth, i, keep_slot, totals, lengths, kpos,
                kvel, kvlt, errs, errv, pprogs, pregs, ties, left, leave_boot, cut_term, clock,
                before, q0, tkeys, dbase, dcells):
    """Play training rounds from round ``rnd`` while the storage surely suffices.

    A round adds at most ``steps + 1`` rows, so rounds are played while
    ``ns + steps + 1 <= capacity`` (rows and hash slots at load 1/2); the caller grows the
    storage and calls again. ``rmax[s]``/``rarg[s]`` cache the largest entry of row ``s`` and
    its lowest index (what Python's ``max`` and ``numpy.argmax`` give), kept exact after every
    update. ``trk`` is the cart's :class:`~cartpos.core.dynamics.Track`, stepped by
    :func:`~cartpos.core.dynamics.transition`. Returns ``(rnd, t, ns)``: next round, global
    step count and row count. A failed check is recorded in ``errs[i]``/``errv[i]`` and ends
    the call at once.

    Variant switches (runtime scalars, all 0 for the paper's text; see
    :mod:`cartpos.learn.qlearning`): ``ties`` 0 first / 1 last / 2 random (``tkeys[i]``);
    ``left`` reward of the state left; ``leave_boot`` bootstrap after leaving; ``cut_term``
    no bootstrap on the cut last step; ``clock`` 1-2 index the draws by the slot
    ``rnd * steps + k``; ``before`` bounds checked before the reward; ``q0`` initial Q-value.
    One loop serves the paper's text and every variant: each switch is read only behind
    ``tkeys is not None``, which is None exactly when every switch is 0
    (:func:`cartpos.learn.engine.pack.variant_args`). numba prunes those branches when it
    compiles the specialisation for the paper's text, so its loop holds no switch, neither
    in speed (``benchmarks/bench_variants.py``) nor in compile time; the other
    specialisation compiles the loop with them.

    Table switch: ``dcells`` 0 keys the rows through the hash table; ``dcells`` > 0 (the
    run's row of :func:`cartpos.learn.engine.dense.dense_args`) through the dense table of
    cells ``dbase ..`` (``dcells`` of them, in the hash table's slots; :func:`dense_slot`).
    It is read at run time, so one specialisation serves both tables. A state to be stored
    without a cell ends the run with kind :data:`DENSE_MISS`.
    """
    dt = trk.dt
    x_min = trk.x_min
    cap = min(rarg.size, q.size // na)
    hcap = ht.size // 2
    if dcells != 0:  # the cells have their slots: only the rows bound a round
        hcap = 2 * (cap + steps + 1)
    while rnd < n_rounds and ns + steps + 1 <= cap and 2 * (ns + steps + 1) <= hcap:
        slot = keep_slot[rnd // rounds]
        rr = rnd % rounds
        x = x0
        v = v0
        s, ns = enter_state(q, keys, rmax, rslot, ht, shift, ns, na, kcode, use_v, x, v,
                            x_min, width, vwidth, q0, dbase, dcells)
        if dcells != 0 and s < 0:
            record_error(errs, errv, i, DENSE_MISS, TRAINING, rnd, _ZERO, x, v, 0.0, x, v, 0.0)
            return rnd, t, ns
        if slot >= 0:
            kpos[i, slot, rr, 0] = x
            kvel[i, slot, rr, 0] = v
        total = 0.0
        ps = 0.0
        if pprogs is not None:
            ps = run_body(pprogs[i], pregs, x, v, 0.0, 0.0, 0.0)
        k = 0
        while k < steps:
            base = s * na
            a = -1
            j = t
            if tkeys is not None and clock != 0:  # the draws' index (see eps_clock)
                j = rnd * steps + k
            if j < n_eps:
                a = acts[_ix(off + j)]
            if a < 0:
                if tkeys is not None and ties != 0:
                    a = tie_pick(q, base, na, ties, tkeys[i], t)
                else:
                    a = rarg[_ix(s)]
            V = vrow[_ix(a)]
            xb = x
            vb = v
            x, v, out, ok = checked_step(trk, xb, vb, V, errs, errv, i, TRAINING, rnd, k + 1)
            if not ok:
                return rnd, t, ns
            if tkeys is not None and before and out:  # bounds before the reward: no update
                t += 1
                k += 1
                if slot >= 0:
                    kpos[i, slot, rr, k] = x
                    kvel[i, slot, rr, k] = v
                    kvlt[i, slot, rr, k - 1] = V
                break
            rt = step_reward(rcode, ufn, progs, regs, target, dt, xb, vb, V, x, v, tkeys, left,
                             i)
            if not math.isfinite(rt):
                record_error(errs, errv, i, REWARD, TRAINING, rnd, k + 1, xb, vb, V, x, v, rt)
                return rnd, t, ns
            total += rt
            if not math.isfinite(total):
                record_error(errs, errv, i, TOTAL, TRAINING, rnd, k + 1, xb, vb, V, x, v,
                             total)
                return rnd, t, ns
            rq = rt
            if pprogs is not None:
                pn = 0.0
                if not out:
                    pn = run_body(pprogs[i], pregs, x, v, 0.0, 0.0, 0.0)
                if not (math.isfinite(ps) and math.isfinite(pn)):
                    record_error(errs, errv, i, POTENTIAL, TRAINING, rnd, k + 1, xb, vb, V,
                                 x, v, pn if math.isfinite(ps) else ps)
                    return rnd, t, ns
                rq = shaped_reward(rt, gamma, ps, pn)
                if not math.isfinite(rq):
                    record_error(errs, errv, i, SHAPED, TRAINING, rnd, k + 1, xb, vb, V, x,
                                 v, rq)
                    return rnd, t, ns
                ps = pn
            qsa = q[_ix(base + a)]
            s2 = -1
            boot = not out
            if tkeys is not None and leave_boot:
                boot = True
            if not boot:
                new = qsa + lr * (rq - qsa)
            else:
                k1, k2 = state_key(kcode, use_v, x, v, x_min, width, vwidth)
                if k1 == _KEY_OVERFLOW or k2 == _KEY_OVERFLOW:
                    record_error(errs, errv, i, KEY, TRAINING, rnd, k + 1, xb, vb, V, x, v, 0.0)
                    return rnd, t, ns
                if dcells == 0:
                    s2, ns1 = row_of_key(k1, k2, ns, keys, rslot, ht, use_v, shift)
                else:
                    j = dense_slot(kcode, x, k1, dbase, dcells)
                    if j < 0:
                        record_error(errs, errv, i, DENSE_MISS, TRAINING, rnd, k + 1, xb, vb,
                                     V, x, v, 0.0)
                        return rnd, t, ns
                    s2, ns1 = dense_row(j, k1, k2, ns, keys, rslot, ht)
                if tkeys is not None and q0 != 0.0 and ns1 != ns:
                    fill_row(q, rmax, s2, na, q0)
                ns = ns1
                if tkeys is not None and cut_term and not out and k + 1 == steps:
                    new = qsa + lr * (rq - qsa)
                else:
                    new = qsa + lr * (rq + gamma * rmax[_ix(s2)] - qsa)
            if not math.isfinite(new):
                record_error(errs, errv, i, QVALUE, TRAINING, rnd, k + 1, xb, vb, V, x, v, new)
                return rnd, t, ns
            q[_ix(base + a)] = new
            m = rmax[_ix(s)]
            g = rarg[_ix(s)]
            if new > m:
                rmax[_ix(s)] = new
                rarg[_ix(s)] = a
            elif a == g:
                if new < m:
                    g = row_argmax(q[base:base + na], 0, na)
                    rarg[_ix(s)] = g
                    rmax[_ix(s)] = q[_ix(base + g)]
            elif new == m and a < g:
                rarg[_ix(s)] = a
            t += 1
            k += 1
            if slot >= 0:
                kpos[i, slot, rr, k] = x
                kvel[i, slot, rr, k] = v
                kvlt[i, slot, rr, k - 1] = V
            if out:
                break
            s = s2
        totals[i, rnd] = total
        lengths[i, rnd] = k
        rnd += 1
    return rnd, t, ns


@njit(cache=True, nogil=True)
def batch_kernel(w, workers, ip, fp, volts, acts, progs, images, ufn, samples, rounds, steps,
                 keep_slot, totals, lengths, kpos, kvel, kvlt, gpos, gvel, gvlt, grew, gterm, ev,
                 epos, evel, evlt, erew, eterm, tsteps, nstates, errs, errv, q_out, k_out,
                 pprogs, pimages, ties, left, leave_boot, cut_term, clock, before, q0, tkeys,
                 dense):
    """Train runs ``w, w + workers, ...`` of the packed batch (worker ``w`` of ``workers``).

    It runs without the GIL, so :func:`cartpos.learn.engine.batch.train_batch` calls it for every
    worker at once from a thread pool (numba's ``parallel=True`` did the same with ``prange``,
    at about 8 CPU-s more of compile time). The worker trains its runs in turn in one
    workspace (``q`` flat with row ``s`` at ``q[s * na:(s + 1) * na]``, flat key pairs, row
    caches, hash table), cleared between runs and grown by doubling between rounds (so that
    the rounds run on fixed arrays), so no run pays for fresh memory; each run writes only
    its own rows of the outputs. A failed check (``errs[i, 0] != 0``) ends run ``i`` there:
    its outputs are then incomplete. The Q-table of run ``i`` is copied into
    ``q_out[i]``/``k_out[i]`` when it has at most ``q_out.shape[1]`` rows (``nstates[i]``
    tells the caller whether it fitted). The trailing arguments are the chunk's variant
    switches (:func:`play_rounds`) and the runs' tie keys (``tkeys`` None: the paper's text),
    then the table switch ``dense``: an ``(n, 2)`` int64 array of the runs' dense tables
    (``base, cells`` per run, :mod:`cartpos.learn.engine.dense`), whose cells take the hash
    table's slots, one each, or :data:`NO_DENSE` (no rows: the hash table). An array either
    way, so both tables share one specialisation.

    Returns the workspace of the worker's last run, not cleared: ``(q, keys, ns)`` with row
    ``r`` at ``q[r * na:(r + 1) * na]`` and its key pair at ``keys[2 r:2 r + 2]``. So one run
    (``workers = 1``, one row of inputs) gives its whole Q-table whatever its size: what
    :func:`cartpos.learn.engine.train_one` returns (one kernel serves both). The run's steps are
    in this one function, not a function of their own: each level of compiled calls costs
    its callees' optimisation and machine code once more on the first compile.
    """
    n = ip.shape[0]
    cap = q_out.shape[1]
    rows = _INIT_ROWS
    while rows < 2 * (steps + 1):
        rows *= 2
    q, keys, rmax, rarg, rslot, ht, shift = new_workspace(rows)
    if dense.shape[0] > 0:  # a slot per cell of the largest table
        most = _ZERO
        for i in range(w, n, workers):
            most = max(most, dense[i, 1])
        if most > ht.size // 2:
            ht = filled(2 * most, _EMPTY)
    regs = zeros(images.shape[1])
    pregs = zeros(pimages.shape[1])
    ns = _ZERO
    for i in range(w, n, workers):
        if i != w:  # the previous run's rows: clear them for this one
            clear_workspace(q, rmax, rarg, rslot, ht, ns, ip[i - workers, IP_N_ACTIONS])
        code = ip[i, IP_INTEGRATOR]
        rcode = ip[i, IP_REWARD]
        kcode = ip[i, IP_KEYING]
        use_v = ip[i, IP_USE_V] != 0
        na = ip[i, IP_N_ACTIONS]
        n_eps = ip[i, IP_N_EPS]
        off = ip[i, IP_OFFSET]
        dt = fp[i, FP_DT]
        alpha = fp[i, FP_ALPHA]
        beta = fp[i, FP_BETA]
        target = fp[i, FP_TARGET]
        x_min = fp[i, FP_XMIN]
        x_max = fp[i, FP_XMAX]
        x0 = fp[i, FP_X0]
        v0 = fp[i, FP_V0]
        xv = fp[i, FP_XV]
        xV = fp[i, FP_XVV]
        vv = fp[i, FP_VV]
        vV = fp[i, FP_VVV]
        lr = fp[i, FP_LR]
        gamma = fp[i, FP_GAMMA]
        width = fp[i, FP_WIDTH]
        vwidth = fp[i, FP_VWIDTH]
        vrow = volts[i]
        dbase = _ZERO
        dcells = _ZERO
        if dense.shape[0] > 0:
            dbase = dense[i, 0]
            dcells = dense[i, 1]
        trk = Track(code, dt, alpha, beta, xv, xV, vv, vV, x_min, x_max)
        if progs is not None:
            for j in range(regs.size):
                regs[j] = images[i, j]
            run_prologue(progs[i], regs, target, dt)
        if pprogs is not None:
            for j in range(pregs.size):
                pregs[j] = pimages[i, j]
            run_prologue(pprogs[i], pregs, target, dt)

        ns = _ZERO
        t = _ZERO
        rnd = _ZERO
        n_rounds = samples * rounds
        while rnd < n_rounds:
            need = ns + steps + 1
            rows = rarg.size
            while rows < need:
                rows *= 2
            if rows > rarg.size or rows * na > q.size:
                q, keys, rmax, rarg, rslot = grow_rows(q, keys, rmax, rarg, rslot, ns, na,
                                                       rows)
            if dcells == 0:
                while 2 * need > ht.size // 2:
                    ht, shift = grow_table(keys, rslot, ns, ht, use_v, shift)
            rnd, t, ns = play_rounds(
                q, keys, rmax, rarg, rslot, ht, shift, ns, na, acts, off, n_eps, t, rnd,
                n_rounds, rounds, vrow, trk, rcode, progs, regs, ufn, kcode, use_v, steps,
                target, x0, v0, lr, gamma, width, vwidth, i, keep_slot, totals, lengths, kpos,
                kvel, kvlt, errs, errv, pprogs, pregs, ties, left, leave_boot, cut_term, clock,
                before, q0, tkeys, dbase, dcells)
            if errs[i, 0] != 0:
                break
        tsteps[i] = t
        nstates[i] = ns
        if errs[i, 0] == 0:
            gterm[i] = greedy_rollout(
                q, na, keys, ht, shift, vrow, trk, rcode, progs, regs, ufn, kcode, use_v,
                steps, target, x0, v0, width, vwidth, gpos[i], gvel[i], gvlt[i], grew[i], i,
                GREEDY, errs, errv, ties, left, before, tkeys, n_rounds * steps, dbase,
                dcells)
            for e in range(ev.shape[1]):
                if errs[i, 0] != 0:
                    break
                etrk = Track(code, dt, ev[i, e, 0], ev[i, e, 1], ev[i, e, 2], ev[i, e, 3],
                             ev[i, e, 4], ev[i, e, 5], x_min, x_max)
                eterm[i, e] = greedy_rollout(
                    q, na, keys, ht, shift, vrow, etrk, rcode, progs, regs, ufn, kcode, use_v,
                    steps, target, x0, v0, width, vwidth, epos[i, e], evel[i, e], evlt[i, e],
                    erew[i, e], i, EVAL + e, errs, errv, ties, left, before, tkeys,
                    n_rounds * steps, dbase, dcells)
        if ns <= cap and errs[i, 0] == 0:
            for r in range(ns):
                for a in range(na):
                    q_out[i, r, a] = q[r * na + a]
                k_out[i, r, 0] = keys[2 * r]
                k_out[i, r, 1] = keys[2 * r + 1]
    return q, keys, ns

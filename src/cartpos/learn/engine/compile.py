"""Loading the compiled kernel from numba's on-disk cache, or compiling it: a stage of its own.

The first use after an install compiles the kernel's specialisation a command needs (numba
caches it next to :mod:`cartpos.learn.engine.kernels`; :data:`COMPILE_NOTE` says how long it takes),
and each other specialisation the first time it is needed (reward expressions, shaping
potentials, variant switches); loading one from the cache takes a fraction of a second.
:func:`ensure_compiled` does either up front, with the argument types the engine passes
(built by :mod:`cartpos.learn.engine.pack`), and says so on stderr only when it really compiles: one
line before (so a progress bar never sits at 0 % while numba works) and one with the time it
took. :func:`cartpos.learn.engine.train_batch` and :func:`~cartpos.learn.engine.train_fast` call it
themselves; a command that shows a progress bar calls it first.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

from cartpos.infra.io import write_text
from cartpos.learn.engine import kernels as K
from cartpos.learn.engine.jitted import physics_fingerprint
from cartpos.learn.engine.pack import (
    Outputs,
    draw,
    eval_params,
    pack,
    pack_potentials,
    reward_plan,
    schedule,
    variant_args,
)

_CHECKED = False
_READY: set[tuple[bool, bool, bool]] = set()

COMPILE_NOTE = "about 8 CPU-s; a first reward expression about 7 more"
"""How long a first compile takes, measured by ``benchmarks/bench_compile.py`` on this code."""


def cache_path() -> str | None:
    """The folder of the kernels' numba cache (None if numba has none)."""
    return getattr(getattr(K.batch_kernel, "_cache", None), "cache_path", None)


def _dispatchers() -> list:
    return [d for d in (getattr(K, n) for n in dir(K))
            if isinstance(d, numba.core.registry.CPUDispatcher)]


def check_cache() -> None:
    """Flush the kernels' on-disk cache if the physics, rewards or checks changed since.

    numba invalidates a cached function only when *its own* file changes, but the kernels
    embed the compiled physics of :mod:`cartpos.core.dynamics`, the rewards and the checks; a
    stamp of those sources (:func:`~cartpos.learn.engine.jitted.physics_fingerprint`) next to the
    cache keeps a stale kernel from being loaded.
    """
    global _CHECKED
    if _CHECKED:
        return
    _CHECKED = True
    path = cache_path()
    if not path:
        return
    fp = physics_fingerprint()
    stamp = os.path.join(path, "cartpos_engine_physics.sha256")
    try:
        with open(stamp, encoding="ascii") as fh:
            old = fh.read().strip()
    except OSError:
        old = None
    if old == fp:
        return
    if old is not None:
        for d in _dispatchers():
            try:
                d._cache.flush()
            except Exception:  # pragma: no cover - best effort on exotic caches
                pass
    try:
        os.makedirs(path, exist_ok=True)
        write_text(Path(stamp), fp + "\n")
    except OSError:  # pragma: no cover - read-only install: nothing cached there either
        pass


def kernel_signatures(programs: bool = False, potentials: bool = False,
                      variants: bool = False) -> list[tuple[object, tuple]]:
    """``(dispatcher, argument types)`` of the kernels the engine calls, as it calls them.

    ``programs``: the specialisation for reward expressions, else the one for the others;
    ``potentials``: the one for shaped runs, else the one for unshaped runs; ``variants``: the
    one for runs with variant switches (:mod:`cartpos.learn.qlearning`), else the one for
    the paper's text.
    """
    from cartpos.learn.train_config import TrainConfig

    reward = "expr:x_next" if programs else "sparse"
    c = TrainConfig(reward=reward, samples=1, rounds=1, steps=1, n_train=1,
                    potential="x" if potentials else "", ties="last" if variants else "first")
    plans = {c.reward: reward_plan(c.reward)}
    ip, fp, volts, progs, images = pack([c], plans, len(c.voltages))
    acts = draw([c], ip)
    ev = eval_params([c], None)
    out = Outputs.empty(1, 1, 1, 1, 1, 0)
    batch = (0, 1, ip, fp, volts, acts, progs, images, K.no_function, 1, 1, 1,
             np.zeros(1, np.int64), *out.kernel_args(ev), np.zeros((1, 0, 1)),
             np.zeros((1, 0, 2), np.int64), *pack_potentials([c]), *variant_args([c]))
    fold = (np.zeros(1), schedule(c), np.zeros(1, np.int32))
    typeof = numba.typeof
    return [(d, tuple(typeof(a) for a in args)) for d, args in
            ((K.fold_draws, fold), (K.batch_kernel, batch))]


def _is_cached(dispatcher, sig: tuple) -> bool | None:
    """Whether numba's cache index holds ``sig`` for ``dispatcher`` (None: cannot tell)."""
    try:
        cache = dispatcher._cache
        key = cache._index_key(sig, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # numba internals changed: do not guess
        return None


def ensure_compiled(*, programs: bool = False, quiet: bool = False, potentials: bool = False,
                    variants: bool = False) -> float:
    """Load the training kernel's specialisations a command needs from the cache, or compile.

    Only what is asked for is compiled: each specialisation is compiled the first time some
    command needs it, and cached for every later process.

    Parameters
    ----------
    programs : bool
        Also the kernel's specialisation for reward expressions (``expr:``).
    potentials : bool
        Also its specialisations for shaped runs (a ``potential``).
    variants : bool
        Also its specialisations for runs with variant switches.
    quiet : bool
        Say nothing on stderr.

    Returns
    -------
    float
        Seconds spent compiling (0.0 when everything was loaded from the cache, or was ready).
    """
    wanted = [(p, q, v) for p in ((False, True) if programs else (False,))
              for q in ((False, True) if potentials else (False,))
              for v in ((False, True) if variants else (False,))]
    todo = [w for w in wanted if w not in _READY]
    if not todo:
        return 0.0
    check_cache()
    sigs = [s for w in todo for s in kernel_signatures(*w)]
    known = [_is_cached(d, s) for d, s in sigs]
    announce = not quiet and any(k is False for k in known)
    if announce:
        sys.stderr.write("cartpos: compiling the training engine (first use after an install "
                         f"or an engine change; {COMPILE_NOTE}) ...\n")
        sys.stderr.flush()
    misses = sum(sum(d.stats.cache_misses.values()) for d, _ in sigs)
    t0 = time.perf_counter()
    for d, s in sigs:
        d.compile(s)
    elapsed = time.perf_counter() - t0
    compiled = sum(sum(d.stats.cache_misses.values()) for d, _ in sigs) > misses
    _READY.update(todo)
    if compiled and not quiet:
        sys.stderr.write(f"cartpos: compiled the training engine in {elapsed:.1f} s (cached "
                         f"in {cache_path()})\n")
    return elapsed if compiled else 0.0

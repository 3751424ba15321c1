"""Loading the compiled kernel from numba's on-disk cache, or compiling it: a stage of its own.

The first use after an install compiles the kernel's specialisation a command needs (numba
caches it next to :mod:`cartpos.learn.engine.kernels`; :data:`COMPILE_NOTE` says how long it takes),
and each other specialisation the first time it is needed (reward expressions, shaping
potentials, variant switches); loading one from the cache takes a fraction of a second.
:func:`ensure_compiled` does either up front, with the argument types the engine passes
(built by :mod:`cartpos.learn.engine.pack`), and says so on stderr only when it really compiles: one
line before naming each specialisation it compiles, why (an install, an engine change, or a
specialisation not used before) and the wall time to expect on this machine
(:func:`compile_estimate`); a heartbeat with the elapsed seconds while numba works
(:class:`cartpos.infra.heartbeat.Heartbeat`); and one line with the time it took, which the next
estimate uses. :func:`cartpos.learn.engine.train_batch` and
:func:`~cartpos.learn.engine.train_one` call it themselves; a command that shows a progress
bar calls it first.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from pathlib import Path

import numba
import numpy as np

from cartpos.infra.heartbeat import Heartbeat, notice, seconds_words
from cartpos.infra.io import write_json, write_text
from cartpos.learn.engine import kernels as K
from cartpos.learn.engine.draws import draw_folded, exploration_words
from cartpos.learn.engine.jitted import physics_fingerprint
from cartpos.learn.engine.pack import (
    Outputs,
    draw,
    eval_params,
    has_variants,
    pack,
    pack_potentials,
    reward_plan,
    schedule,
    variant_args,
)
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import reward_kind

_CHECKED = False
_READY: set[tuple[bool, bool, bool]] = set()
_WHY = "first use of this specialisation"
"""Why a compile happens, set by :func:`check_cache`: a fresh cache, a changed engine, or a
specialisation this cache has not held before."""

COMPILE_CPU_S = {"default": 8, "expression": 7}
"""CPU seconds a first compile takes (the default engine; a first reward expression's
specialisation), measured by ``benchmarks/bench_compile.py`` on this code with no CPU hog
beside it (a test checks it against ``benchmarks/records/compile.json``)."""

COMPILE_CPU_S_LOADED = {"default": 13, "expression": 9, "load": 2.0}
"""The same, measured by ``benchmarks/bench_compile.py --load N`` beside N CPU hogs, and the
1-minute load average at its end, with the hogs running (a test checks it against
``benchmarks/records/compile-loaded.json``): a compile on a busy machine costs more CPU-s."""

COMPILE_NOTE = (f"about {COMPILE_CPU_S['default']} CPU-s ({COMPILE_CPU_S_LOADED['default']} "
                f"at load {COMPILE_CPU_S_LOADED['load']:g}); a first reward expression about "
                f"{COMPILE_CPU_S['expression']} ({COMPILE_CPU_S_LOADED['expression']}) more")
"""How long a first compile takes, measured by ``benchmarks/bench_compile.py`` on this code."""


def _cpu_table(load: float) -> dict:
    """The measured CPU-s figures nearer to this load: the loaded ones from their load on."""
    return COMPILE_CPU_S_LOADED if load >= COMPILE_CPU_S_LOADED["load"] > 0 else COMPILE_CPU_S

TIMES_FILE = "cartpos_compile_s.json"
"""Wall seconds the last compile of each specialisation took here (in the cache folder)."""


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
    global _WHY
    if old == fp:
        return
    _WHY = ("first use after an install" if old is None else
            "the engine changed since its cache was made")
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
    the paper's text. Each serves the hash table and the dense table
    (:mod:`cartpos.learn.engine.dense`) alike: the table is a switch read at run time.
    """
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
             np.zeros((1, 0, 2), np.int64), *pack_potentials([c]), *variant_args([c]),
             K.NO_DENSE)
    fold = (exploration_words([0])[0], schedule(c), len(c.voltages), np.zeros(1, np.int32))
    typeof = numba.typeof
    return [(d, tuple(typeof(a) for a in args)) for d, args in
            ((draw_folded, fold), (K.batch_kernel, batch))]


def specialisation_of(configs: TrainConfig | Iterable[TrainConfig]) -> dict[str, bool]:
    """Which compiled specialisation of the kernel ``configs`` need: the one place that says.

    The keywords of :func:`ensure_compiled` and :func:`is_cached` (``programs``: a reward
    expression; ``potentials``: a shaping potential; ``variants``: a variant switch), each
    True when any of ``configs`` (one config, or several) needs it.

    Examples
    --------
    >>> specialisation_of(TrainConfig(reward="expr:-x_next"))
    {'programs': True, 'potentials': False, 'variants': False}
    >>> specialisation_of([TrainConfig(), TrainConfig(potential="x")])
    {'programs': False, 'potentials': True, 'variants': False}
    """
    many = [configs] if isinstance(configs, TrainConfig) else list(configs)
    return {"programs": any(reward_kind(c.reward) == "expression" for c in many),
            "potentials": any(bool(c.potential) for c in many),
            "variants": any(has_variants(c) for c in many)}


def specialisation_name(programs: bool, potentials: bool, variants: bool) -> str:
    """What a specialisation of the kernel is for, in words.

    Examples
    --------
    >>> specialisation_name(False, False, False)
    'the default engine'
    >>> specialisation_name(True, True, False)
    "the engine's specialisation for reward expressions with shaping"
    """
    if not (programs or potentials or variants):
        return "the default engine"
    what = "reward expressions" if programs else "built-in and function rewards"
    extra = [w for w, on in (("shaping", potentials), ("variant switches", variants)) if on]
    return f"the engine's specialisation for {what}" + (f" with {' and '.join(extra)}"
                                                         if extra else "")


def _load_factor() -> tuple[float, float, int]:
    """``(factor, load, cores)``: how much longer a one-thread compile takes here than alone.

    A compile runs on one thread; with ``load`` runnable processes on ``cores`` cores it gets
    about ``cores / (load + 1)`` of a core, so its wall time is its CPU time times
    ``max(1, (load + 1) / cores)``.
    """
    from cartpos.infra.resources import usable_cores

    cores = max(1, usable_cores())
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover - no load average on this platform
        load = 0.0
    return max(1.0, (load + 1.0) / cores), load, cores


def _times_path() -> Path | None:
    path = cache_path()
    return None if not path else Path(path) / TIMES_FILE


def _measured() -> dict[str, dict[str, float]]:
    """The last compile of each specialisation here: ``name -> {"wall_s", "factor"}``."""
    import json

    p = _times_path()
    try:
        d = json.loads(p.read_text(encoding="utf-8")) if p is not None else {}
    except (OSError, ValueError):
        return {}
    if not isinstance(d, dict):
        return {}
    return {k: {"wall_s": float(v["wall_s"]), "factor": float(v["factor"])}
            for k, v in d.items() if isinstance(v, dict)
            and all(isinstance(v.get(f), (int, float)) and v[f] > 0 for f in ("wall_s", "factor"))}


def compile_estimate(names: list[str]) -> tuple[float, str]:
    """Wall seconds to expect for compiling the specialisations ``names`` here, and why.

    The last compile of a specialisation this machine measured (:data:`TIMES_FILE`), scaled
    by today's load against that day's; else :data:`COMPILE_CPU_S` (or, from the load it was
    measured at on, :data:`COMPILE_CPU_S_LOADED`: its expression figure for an expression's
    specialisation, the default engine's for every other) times the load factor of
    :func:`_load_factor`.
    """
    measured = _measured()
    factor, load, cores = _load_factor()
    total, basis = 0.0, set()
    for name in names:
        if name in measured:
            total += measured[name]["wall_s"] * factor / measured[name]["factor"]
            basis.add("the last compile here, scaled by the load")
        else:
            cpu = _cpu_table(load)["expression" if "expressions" in name else "default"]
            total += cpu * factor
            basis.add(f"{cpu} CPU-s at load {load:.1f} on {cores} "
                      f"{'core' if cores == 1 else 'cores'}")
    return total, "; ".join(sorted(basis))


def _remember(times: dict[str, float], factor: float) -> None:
    """Keep each compile's wall time (s) and the load factor it ran under, for the next estimate."""
    p = _times_path()
    if p is None or not times:
        return
    try:
        write_json(p, {**_measured(), **{k: {"wall_s": round(v, 2), "factor": round(factor, 3)}
                                         for k, v in times.items()}})
    except OSError:  # pragma: no cover - read-only cache: the estimate stays the default
        pass


def _is_cached(dispatcher, sig: tuple) -> bool | None:
    """Whether numba's cache index holds ``sig`` for ``dispatcher`` (None: cannot tell)."""
    try:
        cache = dispatcher._cache
        key = cache._index_key(sig, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # numba internals changed: do not guess
        return None


def is_cached(*, programs: bool = False, potentials: bool = False,
              variants: bool = False) -> bool:
    """Whether the kernel's specialisation is loaded here or held by numba's on-disk cache.

    False when a call of :func:`ensure_compiled` with the same switches would compile
    (a fresh cache, a changed engine, or a specialisation not used before), or when numba's
    cache cannot tell.
    """
    w = (programs, potentials, variants)
    if w in _READY:
        return True
    check_cache()
    return all(_is_cached(d, s) is True for d, s in kernel_signatures(*w))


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
    sigs = {w: kernel_signatures(*w) for w in todo}
    cold = [w for w in todo if any(_is_cached(d, s) is False for d, s in sigs[w])]
    names = [specialisation_name(*w) for w in cold]
    announce = not quiet and bool(cold)
    estimate = None
    if announce:
        estimate, basis = compile_estimate(names)
        notice(f"cartpos: compiling {', '.join(names)} ({_WHY}; about "
               f"{seconds_words(estimate)} of wall time here, from {basis}) ...")
    factor = _load_factor()[0]
    all_sigs = [ds for w in todo for ds in sigs[w]]
    misses = sum(sum(d.stats.cache_misses.values()) for d, _ in all_sigs)
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    with Heartbeat("cartpos: compiling", estimate_s=estimate, enabled=announce):
        for w in todo:
            t_w = time.perf_counter()
            for d, s in sigs[w]:
                d.compile(s)
            if w in cold:
                times[specialisation_name(*w)] = time.perf_counter() - t_w
    elapsed = time.perf_counter() - t0
    compiled = sum(sum(d.stats.cache_misses.values()) for d, _ in all_sigs) > misses
    _READY.update(todo)
    if compiled:
        _remember(times, factor)
    if compiled and not quiet:
        notice(f"cartpos: compiled {', '.join(names) or 'the training engine'} in "
               f"{elapsed:.1f} s (cached in {cache_path()})")
    return elapsed if compiled else 0.0

"""Numba-compiled copies of the package's own scalar physics and reward functions.

The engine never retypes a formula: :func:`jit_same` compiles *the very function objects* of
:mod:`cartpos.core.dynamics` and :mod:`cartpos.rewards` (their code objects), after pointing the
plain-Python helpers they call (``step_euler``, ``quadratic``, ``apply_op``, ...) at compiled
twins. So the compiled kernel and the reference loop evaluate identical source, operation for
operation: the physics, the built-in rewards and the reward-program interpreter
(:func:`cartpos.rewards.run_program`). User reward functions are compiled the same way
(without the on-disk cache) by :mod:`cartpos.learn.engine.user_cfunc`.

:func:`physics_fingerprint` hashes those sources; :mod:`cartpos.learn.engine.batch` uses it to
detect a stale on-disk numba cache (numba only checks the kernel's own file).
"""

from __future__ import annotations

import hashlib
import inspect
import types

import numba
from llvmlite import ir
from numba.core import types as nbtypes
from numba.extending import intrinsic

from cartpos import rewards
from cartpos.core import dynamics, keying
from cartpos.learn import finite_checks, greedy
from cartpos.rewards import builtin, libm, potential, program

_JITTED: dict[tuple[int, bool], tuple[types.FunctionType, object]] = {}


@intrinsic
def float_bits(typingctx, x):
    """IEEE-754 bit pattern of a ``float64`` as ``int64`` (compiled ``keying.float_bits``)."""
    if not isinstance(x, nbtypes.Float):
        return None
    sig = nbtypes.int64(nbtypes.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


_NATIVE = {keying.float_bits: float_bits}
"""Package functions numba cannot compile from their Python source, and what replaces them:
the bit reinterpretation of :func:`cartpos.core.keying.float_bits` (``struct`` in Python)."""


def jit_same(fn: types.FunctionType, *, cache: bool = True, python: bool = True):
    """Return ``numba.njit(cache=cache)`` of ``fn`` itself, compiling its helpers the same way.

    Every global name of ``fn`` that refers to a plain Python function is replaced, in a copy
    of ``fn.__globals__``, by its compiled twin (recursively); the code object is unchanged.
    The result is memoised per function. A module may declare ``JIT_OPTIONS`` (numba options
    for its functions) and ``JIT_INLINE`` (names of its functions numba should inline), as
    :mod:`cartpos.rewards.program` does.

    ``python`` False compiles ``fn`` without the wrapper that lets Python call it (numba's
    ``no_cpython_wrapper``): compiled code calls it all the same, and each wrapper, which
    unboxes every argument, is first-compile time spent for nothing. The helpers are always
    compiled so; ``python`` is for ``fn`` itself.
    """
    key = (id(fn), cache, python)
    if key in _JITTED:  # the entry holds fn itself, so its id cannot be reused
        return _JITTED[key][1]
    glb = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        g = glb.get(name)
        if isinstance(g, types.FunctionType) and g in _NATIVE:
            glb[name] = _NATIVE[g]
        elif isinstance(g, types.FunctionType):
            glb[name] = jit_same(g, cache=cache, python=False)
        elif libm.is_libm(g):
            glb[name] = external(g)
    clone = types.FunctionType(fn.__code__, glb, fn.__name__, fn.__defaults__, fn.__closure__)
    clone.__module__ = fn.__module__
    clone.__qualname__ = fn.__qualname__
    clone.__doc__ = fn.__doc__
    options = dict(fn.__globals__.get("JIT_OPTIONS", {}))
    if fn.__name__ in fn.__globals__.get("JIT_INLINE", ()):
        options["inline"] = "always"
    if not python:
        options["no_cpython_wrapper"] = True
    jitted = numba.njit(cache=cache, **options)(clone)
    _JITTED[key] = (fn, jitted)
    return jitted


def external(fn):
    """The numba external function of a C library function bound in :mod:`cartpos.rewards.libm`.

    The compiled code calls the symbol by name (resolved when it is loaded, so it can be
    cached), the very function the reference calls through ctypes.
    """
    sig = nbtypes.float64(*([nbtypes.float64] * len(fn.argtypes)))
    return nbtypes.ExternalFunction(fn.__name__, sig)


off_track = jit_same(dynamics.off_track, python=False)
"""Compiled :func:`cartpos.core.dynamics.off_track` (inlined)."""

transition = jit_same(dynamics.transition)
"""Compiled :func:`cartpos.core.dynamics.transition`: the kernels' one transition."""

reward_value = jit_same(rewards.reward_value, python=False)
"""Compiled :func:`cartpos.rewards.reward_value`."""

run_prologue = jit_same(program.run_prologue, python=False)
"""Compiled :func:`cartpos.rewards.program.run_prologue` (once per run)."""

run_body = jit_same(program.run_body, python=False)
"""Compiled :func:`cartpos.rewards.program.run_body` (once per transition)."""

shaped_reward = jit_same(potential.shaped_reward, python=False)
"""Compiled :func:`cartpos.rewards.potential.shaped_reward`."""

state_key = jit_same(keying.state_key)
"""Compiled :func:`cartpos.core.keying.state_key` (inlined)."""


def physics_fingerprint() -> str:
    """SHA-256 of the sources the kernels embed (dynamics, rewards, keying, checks, greedy)."""
    h = hashlib.sha256()
    for mod in (dynamics, keying, finite_checks, greedy, builtin, program, libm, potential):
        h.update(inspect.getsource(mod).encode("utf-8"))
    return h.hexdigest()

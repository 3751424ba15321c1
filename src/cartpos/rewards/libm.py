"""The C library's math functions, as both engines call them.

Each function here is the C math library's own (``exp``, ``log``, ... of ``libm``), bound with
:mod:`ctypes`: the reference engine calls it through ctypes, and
:func:`cartpos.learn.engine.jitted.jit_same` replaces it, in the compiled twin of every function
that uses it, by a numba external function of the same symbol (resolved when the code is
loaded, so the kernels stay cacheable). So both engines call one implementation and agree to
the bit, whatever numba's or CPython's own math functions do. (CPython's ``math`` calls the
same C functions for all of these but ``hypot``, which it computes its own way; ``libm``'s may
differ from it in the last bit.)

None of them raises: a domain error gives NaN (``log(-1)``, ``sqrt(-1)``), a pole ``-inf``
(``log(0)``) and an overflow ``inf`` (``exp(1000)``), as IEEE 754 and C99 say, so a bad value
shows up as a non-finite reward, which both engines refuse at the same transition
(:mod:`cartpos.learn.finite_checks`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

UNARY: tuple[str, ...] = ("exp", "log", "log1p", "expm1", "sqrt", "tanh", "sin", "cos",
                          "floor", "ceil")
"""One-argument functions of the C library used by reward expressions."""

BINARY: tuple[str, ...] = ("atan2", "hypot")
"""Two-argument functions of the C library used by reward expressions."""


def _library() -> ctypes.CDLL:
    name = ctypes.util.find_library("m") or ("msvcrt" if sys.platform == "win32" else None)
    return ctypes.CDLL(name)


_LIBM = _library()


def _bind(name: str, n_args: int):
    fn = getattr(_LIBM, name)
    fn.restype = ctypes.c_double
    fn.argtypes = [ctypes.c_double] * n_args
    return fn


c_exp = _bind("exp", 1)
c_log = _bind("log", 1)
c_log1p = _bind("log1p", 1)
c_expm1 = _bind("expm1", 1)
c_sqrt = _bind("sqrt", 1)
c_tanh = _bind("tanh", 1)
c_sin = _bind("sin", 1)
c_cos = _bind("cos", 1)
c_floor = _bind("floor", 1)
c_ceil = _bind("ceil", 1)
c_atan2 = _bind("atan2", 2)
c_hypot = _bind("hypot", 2)

FUNCTIONS = {name: globals()[f"c_{name}"] for name in (*UNARY, *BINARY)}
"""Every bound function by its C name."""


def is_libm(obj) -> bool:
    """Whether ``obj`` is one of this module's bound functions (:func:`jit_same` swaps it)."""
    return any(obj is f for f in FUNCTIONS.values())

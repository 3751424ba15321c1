"""User reward functions in the compiled engine.

:func:`compiled_reward` turns a ``module:function`` (or registered) reward into a numba
``cfunc`` of the kernels' fixed type ``float64(x, v, V, x_next, v_next, r, dt)``
(:data:`cartpos.learn.engine.kernels.REWARD_SIGNATURE`). The kernels take it as a first-class
function, so a new user function never recompiles them: only the function itself is compiled
(a fraction of a second, once per process; it is not cached on disk).

How: the user's function is compiled with :func:`cartpos.learn.engine.jitted.jit_same` (so plain
helper functions it calls are compiled too; a function the user already decorated with
``numba.njit`` is used as it is), a position-only ``f(x_next, r)`` is called with those two
arguments, and any exception it raises in compiled code becomes NaN. The kernels' finite check
then stops the run, and :mod:`cartpos.learn.engine.batch` calls the Python function at that very
transition to report what it raised, in the reference engine's words.

Where numba cannot compile the function (it uses Python objects, an unsupported library,
``SystemExit``, ...), or it calls ``print`` (compiled code would write to the C stdout and mix
with a command's ``--json`` output; the reference engine sends it to stderr),
:func:`compiled_reward` gives ``None`` and the reason; the callers then train with the
reference engine and say so on stderr in one line (:func:`fallback_note`).

Integer arithmetic: numba's integers are 64-bit and wrap at 2**63 where Python's grow, so a
function whose typed code does integer ``+ - * ** // %`` (:func:`integer_arithmetic`) is not
compiled: it trains with the reference engine, as above, and both engines' records stay the
same bits.

Parity: the compiled engine agrees with the reference to the bit whenever numba computes the
function's floating-point operations exactly as Python does, which holds for ``+ - * /``,
comparisons, ``abs``, ``min``, ``max`` and branches. ``**`` and ``math`` functions go through
the same C library in both but numba may evaluate ``x ** 2`` as ``x * x``: write powers as
products, or use a reward expression (``expr:``), whose ``**`` is defined alike in both.
"""

from __future__ import annotations

import math
import re
import sys
import types
import warnings

import numba
from numba.core.dispatcher import Dispatcher

from cartpos.learn.engine.jitted import jit_same
from cartpos.learn.engine.kernels import REWARD_SIGNATURE
from cartpos.rewards import canonical_reward, user_function

_COMPILED: dict[str, tuple[object, object | None, str]] = {}
_NOTED: set[str] = set()
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _reason(exc: BaseException) -> str:
    """The informative line of a numba compile error."""
    lines = [_ANSI.sub("", ln).strip() for ln in str(exc).splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith(("Failed in ", "During:", "File "))
             and not ln.startswith("^")]
    text = lines[0] if lines else type(exc).__name__
    return f"{type(exc).__name__}: {text[:160]}"


def _wrap(inner, n_args: int):
    """A 7-argument function calling ``inner`` and turning any exception into NaN."""
    if n_args == 2:
        def call(x, v, V, x_next, v_next, r, dt):
            try:
                return float(inner(x_next, r))
            except Exception:
                return math.nan
    else:
        def call(x, v, V, x_next, v_next, r, dt):
            try:
                return float(inner(x, v, V, x_next, v_next, r, dt))
            except Exception:
                return math.nan
    return call


def _prints(fn, depth: int = 0) -> bool:
    """Whether ``fn`` (or a plain function of its module it calls) names ``print``."""
    code = getattr(fn, "__code__", None)
    if code is None or depth > 3:
        return False
    stack, names = [code], set()
    while stack:
        c = stack.pop()
        names.update(c.co_names)
        stack += [k for k in c.co_consts if isinstance(k, types.CodeType)]
    if "print" in names:
        return True
    glob = getattr(fn, "__globals__", {})
    return any(_prints(glob[n], depth + 1) for n in names
               if isinstance(glob.get(n), types.FunctionType) and glob[n] is not fn)


_INT_OPS = ("binop", "inplace_binop", "unary")


def integer_arithmetic(dispatcher, depth: int = 0) -> str:
    """The first integer-typed arithmetic of a compiled function (or a function it calls).

    ``""`` when there is none. numba's integers are 64-bit and wrap on overflow, Python's are
    unbounded, so a function with integer ``+ - * ** // %`` (or a unary ``-``) could give
    other bits in the two engines; :func:`compiled_reward` leaves such a function to the
    reference engine. Read from the typed IR of every compiled signature of ``dispatcher``
    and, to a depth of 3, of the compiled functions it calls.
    """
    from numba.core import ir
    from numba.core import types as nt

    if depth > 3:
        return ""
    for cres in list(getattr(dispatcher, "overloads", {}).values()):
        ann = cres.type_annotation
        for expr, sig in ann.calltypes.items():
            if (isinstance(expr, ir.Expr) and expr.op in _INT_OPS
                    and isinstance(sig.return_type, nt.Integer)):
                op = getattr(expr.fn, "__name__", str(expr.fn))
                line = getattr(expr.loc, "line", "?")
                return f"integer {op} at line {line} of {ann.func_id.func_qualname}"
        for typ in ann.typemap.values():
            if isinstance(typ, nt.Dispatcher) and typ.dispatcher is not dispatcher:
                found = integer_arithmetic(typ.dispatcher, depth + 1)
                if found:
                    return found
    return ""


def compiled_reward(reward: str) -> tuple[object | None, str]:
    """The numba ``cfunc`` of a user reward, or ``(None, reason)`` if numba cannot compile it.

    Parameters
    ----------
    reward : str
        A registered name or ``module:function`` (it is imported here).

    Returns
    -------
    cfunc or None
        The compiled reward (memoised per reward and function object).
    str
        Why it could not be compiled (empty when it was).

    Raises
    ------
    UnknownNameError, RewardError
        If the reward cannot be loaded or takes neither 2 nor 7 arguments.
    """
    key = canonical_reward(reward)
    fn, n_args = user_function(key)
    hit = _COMPILED.get(key)
    if hit is not None and hit[0] is fn:
        return hit[1], hit[2]
    cf, reason = None, ""
    try:
        if _prints(getattr(fn, "py_func", fn)):
            raise TypeError("it calls print, which compiled code would write to stdout "
                            "(the reference engine sends it to stderr)")
        if isinstance(fn, Dispatcher):
            inner = fn
        elif isinstance(fn, types.FunctionType):
            inner = jit_same(fn, cache=False)
        else:
            raise TypeError(f"{type(fn).__name__} is not a plain Python function")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cf = numba.cfunc(REWARD_SIGNATURE)(_wrap(inner, n_args))
        found = integer_arithmetic(inner)
        if found:
            cf = None
            raise TypeError(f"{found}: compiled integers wrap at 2**63, Python's do not; "
                            "use floats")
    except Exception as exc:  # numba's errors are many; each means "cannot compile"
        cf, reason = None, _reason(exc)
    _COMPILED[key] = (fn, cf, reason)
    return cf, reason


def fallback_note(reward: str, reason: str) -> None:
    """Say once per reward, on stderr, that it trains with the reference engine and why."""
    if reward in _NOTED:
        return
    _NOTED.add(reward)
    sys.stderr.write(f"cartpos: reward {reward!r} cannot run in the compiled engine (numba: "
                     f"{reason}); training it with the reference engine (much slower)\n")

"""User rewards: ``module:function`` and registered callables.

Loading
-------
``"module:function"`` imports ``module`` (which runs that module's code, as any import does) and
takes its attribute ``function`` (a dotted path such as ``Class.method`` is allowed). A module
that is missing, fails while importing (any exception, ``SystemExit`` included), or has no such
callable is refused with one line naming the reward.

Signature
---------
A reward is recognised by how many positional arguments it accepts:

* one that can be called with **7** is a reward of the whole transition,
  ``R(x, v, V, x_next, v_next, r, dt)`` (by position; the names do not matter);
* otherwise one that can be called with **2** is a position-only reward ``R(x_next, r)``
  (the signature cartpos has always had);
* anything else is refused. Required keyword-only parameters are refused too.

Calls
-----
:func:`checked_scorer` turns the function into a reward of the whole transition that checks
every call: an exception (``SystemExit`` included) or a result that is not a real number
(a string, None, a list, ...) becomes a :class:`~cartpos.errors.RewardError` naming the reward,
what went wrong, the source line where it was raised and the transition it was called at.
"""

from __future__ import annotations

import importlib
import inspect
import numbers
import re
import traceback

from cartpos.errors import RewardError, UnknownNameError
from cartpos.rewards.transition import TransitionFn, describe_transition

_DOTTED = r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*"
_SPEC = re.compile(rf"({_DOTTED}):({_DOTTED})")


def check_spec(spec: str) -> str:
    """Return ``spec`` if it has the form ``module:function``, else raise UnknownNameError."""
    if not _SPEC.fullmatch(spec):
        raise UnknownNameError(
            f"bad reward {spec!r}: a user reward is 'module:function' (dotted Python names, "
            "for example 'mypkg.rewards:effort_penalty')"
        )
    return spec


def describe_exception(exc: BaseException) -> str:
    """``Type: message (file:line)`` of an exception raised by user code (one line)."""
    text = str(exc).strip().splitlines()
    msg = f"{type(exc).__name__}: {text[0][:200]}" if text else type(exc).__name__
    frames = traceback.extract_tb(exc.__traceback__) if exc.__traceback__ else []
    if frames:
        last = frames[-1]
        msg += f" ({last.filename}:{last.lineno})"
    return msg


def load_function(spec: str):
    """Import ``module`` of ``"module:function"`` and return its callable ``function``.

    Raises
    ------
    UnknownNameError
        If the module or the function does not exist.
    RewardError
        If importing the module raised (any exception, ``SystemExit`` included).
    """
    module_name, _, path = check_spec(spec).partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module_name.startswith(exc.name):
            raise UnknownNameError(
                f"reward {spec!r}: cannot import module {module_name!r} ({exc})"
            ) from None
        raise RewardError(f"reward {spec!r}: importing module {module_name!r} failed: "
                          f"{describe_exception(exc)}") from None
    except (Exception, SystemExit) as exc:
        raise RewardError(f"reward {spec!r}: importing module {module_name!r} failed: "
                          f"{describe_exception(exc)}") from None
    obj = module
    for part in path.split("."):
        obj = getattr(obj, part, None)
    if not callable(obj):
        raise UnknownNameError(f"reward {spec!r}: module {module_name!r} has no function "
                               f"{path!r}")
    return obj


def arity(fn, name: str) -> int:
    """How ``fn`` is called as a reward: 7 (the whole transition) or 2 (``x_next, r``).

    Raises
    ------
    RewardError
        If ``fn`` accepts neither 7 nor 2 positional arguments, needs keyword-only ones, or
        its signature cannot be read.
    """
    target = getattr(fn, "py_func", fn)  # a numba dispatcher: its Python function
    try:
        sig = inspect.signature(target)
    except (TypeError, ValueError):
        raise RewardError(f"reward {name!r}: cannot read the signature of {fn!r}") from None
    params = list(sig.parameters.values())
    kinds = inspect.Parameter
    positional = [p for p in params if p.kind in (kinds.POSITIONAL_ONLY,
                                                  kinds.POSITIONAL_OR_KEYWORD)]
    required = [p for p in positional if p.default is p.empty]
    varargs = any(p.kind == kinds.VAR_POSITIONAL for p in params)
    if any(p.kind == kinds.KEYWORD_ONLY and p.default is p.empty for p in params):
        raise RewardError(f"reward {name!r} has required keyword-only parameters {sig}; a "
                          "reward takes 2 arguments (x_next, r) or 7 (x, v, V, x_next, "
                          "v_next, r, dt)")
    for n in (7, 2):
        if len(required) <= n and (varargs or n <= len(positional)):
            return n
    raise RewardError(f"reward {name!r} has the signature {sig}; a reward takes 2 arguments "
                      "(x_next, r) or 7 (x, v, V, x_next, v_next, r, dt)")


def checked_scorer(fn, n_args: int, name: str) -> TransitionFn:
    """A reward of the whole transition calling ``fn`` and checking each call.

    Parameters
    ----------
    fn : callable
        The user's function.
    n_args : {2, 7}
        Its :func:`arity`.
    name : str
        The reward's name (for messages).

    Returns
    -------
    callable
        ``score(x, v, V, x_next, v_next, r, dt) -> float``; raises
        :class:`~cartpos.errors.RewardError` when ``fn`` raises or returns a non-number.
    """
    def score(x: float, v: float, V: float, x_next: float, v_next: float, r: float,
              dt: float) -> float:
        try:
            y = fn(x_next, r) if n_args == 2 else fn(x, v, V, x_next, v_next, r, dt)
        except (Exception, SystemExit) as exc:
            raise RewardError(
                f"reward {name!r} raised {describe_exception(exc)} at "
                f"{describe_transition(x, v, V, x_next, v_next)}"
            ) from None
        if type(y) is float:
            return y
        if isinstance(y, numbers.Real):
            return float(y)
        text = repr(y)
        text = text if len(text) <= 40 else text[:37] + "..."
        what = "None" if y is None else f"{type(y).__name__} {text}"
        raise RewardError(
            f"reward {name!r} returned {what}, not a number, at "
            f"{describe_transition(x, v, V, x_next, v_next)}"
        )

    return score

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
every call: an exception (``SystemExit`` included, and a ``KeyboardInterrupt`` the function
raises itself, which is not the user's Ctrl-C) or a result that is not a real number (a string,
None, a bool, a list, an integer too large for a float, ...) becomes a
:class:`~cartpos.errors.RewardError` naming the reward, what went wrong, the source line where
it was raised and the transition it was called at. Whatever the function (or its module, while
it is imported) prints goes to stderr, so it never mixes with a command's ``--json`` output.
Its first call is made twice: a function that gives two values for one transition (it draws
random numbers, or keeps state) is named on stderr, once, as making runs irreproducible.

Process state
-------------
User code runs with three guards, at import and at every call: what it prints goes to stderr
(``sys.stdout``; a command with ``--json`` also sends file descriptor 1 there, see
:mod:`cartpos.cli.stdout`); a change of the working folder (``os.chdir``) is undone when it
returns, with one notice on stderr, so relative paths (``--out``, ``--store``) keep meaning
what they meant; and ``os._exit(n)`` raises :class:`ExitCalled` instead of ending the process,
so it is reported as the function's error, in one line (``os.chdir`` / ``os.fchdir`` and
``os._exit`` are swapped for guards while user code runs: two attribute stores per call).
What cannot be caught: a function that kills its own process (``os.kill(os.getpid(),
SIGKILL)``, ``os.abort()``), or calls ``os._exit`` / ``os.chdir`` through a reference to the C
function taken before cartpos loaded it.

Identity
--------
:func:`code_identity` hashes the function's module source file and the function's own
bytecode, constants and defaults: a study keys a user reward's runs on it
(:func:`cartpos.study.spec.config_key`), so a changed function never joins the runs of the old.
"""

from __future__ import annotations

import contextlib
import dis
import hashlib
import importlib
import inspect
import json
import numbers
import os
import re
import sys
import traceback

from cartpos.errors import RewardError, UnknownNameError
from cartpos.rewards.rng_guard import check_rng
from cartpos.rewards.transition import TransitionFn, describe_transition

_REAL_EXIT = os._exit
"""``os._exit`` as loaded: what :func:`_exit_called` calls outside the guarded process."""

_PID = os.getpid()


class ExitCalled(SystemExit):
    """User code called ``os._exit(n)``: raised instead, so it is reported, not obeyed."""


def _exit_called(code: int = 0) -> None:
    """``os._exit`` while user code runs: raise :class:`ExitCalled` (a forked child exits)."""
    if os.getpid() != _PID:
        _REAL_EXIT(code)
    raise ExitCalled(f"called os._exit({code!r}), which would end the process unreported")


_REAL_CHDIR = os.chdir
_REAL_FCHDIR = os.fchdir
_CWD_BEFORE: list[str | None] = [None]
"""The working folder before user code first changed it (``None``: not changed)."""

_CWD_NOTED: set[str] = set()


def _getcwd() -> str | None:
    try:
        return os.getcwd()
    except OSError:
        return None


def _chdir_called(path) -> None:
    """``os.chdir`` while user code runs: remember the folder to come back to, then obey."""
    if _CWD_BEFORE[0] is None:
        _CWD_BEFORE[0] = _getcwd()
    _REAL_CHDIR(path)


def _fchdir_called(fd) -> None:
    if _CWD_BEFORE[0] is None:
        _CWD_BEFORE[0] = _getcwd()
    _REAL_FCHDIR(fd)


def _guard() -> None:
    os._exit = _exit_called
    os.chdir = _chdir_called
    os.fchdir = _fchdir_called


def _unguard(name: str) -> None:
    """Put ``os`` back and undo a change of the working folder (one notice per reward)."""
    os._exit = _REAL_EXIT
    os.chdir = _REAL_CHDIR
    os.fchdir = _REAL_FCHDIR
    _back_home(name)


def _back_home(name: str) -> None:
    """Undo a change of the working folder by user code (one notice per reward)."""
    before = _CWD_BEFORE[0]
    if before is None:
        return
    _CWD_BEFORE[0] = None
    if _getcwd() == before:
        return
    with contextlib.suppress(OSError):
        _REAL_CHDIR(before)
    if name not in _CWD_NOTED:
        _CWD_NOTED.add(name)
        sys.stderr.write(f"cartpos: note: reward {name!r} changed the working folder; cartpos "
                         f"changed it back to {before!r}, so its outputs stay where asked\n")


@contextlib.contextmanager
def user_code(name: str) -> object:
    """The guards of user code for the block: stdout, the working folder, ``os._exit``."""
    saved = sys.stdout
    sys.stdout = sys.stderr
    _guard()
    try:
        yield
    finally:
        _unguard(name)
        sys.stdout = saved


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
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep
    frames = [f for f in frames if not os.path.abspath(f.filename).startswith(package)] \
        or frames  # the user's line, not a guard of cartpos's that raised for it
    if frames:
        last = frames[-1]
        msg += f" ({last.filename}:{last.lineno})"
    return msg


@contextlib.contextmanager
def user_stdout() -> object:
    """Send what Python code prints to stderr for the block (``sys.stdout`` only; cheap)."""
    saved = sys.stdout
    sys.stdout = sys.stderr
    try:
        yield
    finally:
        sys.stdout = saved


@contextlib.contextmanager
def user_stdout_fd() -> object:
    """Send file descriptor 1 to stderr for the block (and ``sys.stdout``).

    Compiled user code (numba's ``print`` writes to the C stdout) cannot then mix with a
    command's output either.
    """
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):  # no real fd 1 (a test's capture)
        with user_stdout():
            yield
        return
    try:
        os.dup2(2, 1)
        with user_stdout():
            yield
    finally:
        with contextlib.suppress(OSError):
            os.dup2(saved, 1)
        os.close(saved)


_RAISE = {dis.opmap[n] for n in ("RAISE_VARARGS", "RERAISE") if n in dis.opmap}


def raised_by_code(exc: BaseException) -> bool:
    """Whether ``exc`` (a ``KeyboardInterrupt``) was raised by a ``raise`` in user code.

    A Ctrl-C arrives between two bytecodes of whatever runs; a ``raise KeyboardInterrupt``
    in the user's function stops at a raise instruction of a frame outside cartpos. So a
    user's interrupt is passed on as an interrupt, and the function's own is its error.
    """
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    code = tb.tb_frame.f_code
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if os.path.abspath(code.co_filename).startswith(package + os.sep):
        return False  # cartpos's own (the SIGTERM handler raises Terminated there)
    try:
        return code.co_code[tb.tb_lasti] in _RAISE
    except IndexError:
        return False


def _digest(obj, h, depth: int = 0) -> None:
    """Feed a deterministic description of a code object or constant into ``h``."""
    if depth > 20:
        h.update(b"<deep>")
        return
    if inspect.iscode(obj):
        h.update(obj.co_code)
        for part in (obj.co_names, obj.co_varnames, obj.co_freevars, obj.co_cellvars):
            h.update(repr(part).encode())
        for c in obj.co_consts:
            _digest(c, h, depth + 1)
    elif isinstance(obj, (frozenset, set)):
        h.update(b"set")
        for r in sorted(repr(v) for v in obj):
            h.update(r.encode())
    elif isinstance(obj, (tuple, list)):
        h.update(b"(")
        for v in obj:
            _digest(v, h, depth + 1)
        h.update(b")")
    elif inspect.isfunction(obj):
        h.update(obj.__qualname__.encode())
        _digest(obj.__code__, h, depth + 1)
    elif obj is None or isinstance(obj, (bool, int, float, complex, str, bytes)):
        h.update(repr(obj).encode())
    else:
        h.update(type(obj).__qualname__.encode())
    h.update(b"|")


def code_identity(fn, name: str) -> dict:
    """What identifies a user reward's code: its module's source and its own bytecode.

    Parameters
    ----------
    fn : callable
        The loaded function (a numba dispatcher stands for its Python function).
    name : str
        The reward's spec (for the record).

    Returns
    -------
    dict
        ``reward``, ``module`` (its name), ``file`` (the source file found, or ``None``),
        ``module_sha256`` (of that file's bytes, ``None`` without one), ``function_sha256``
        (of the bytecode, constants, names, defaults and closure of the function) and
        ``code_id`` (16 hex digits over both hashes; the file's path is not part of it).
    """
    target = getattr(fn, "py_func", fn)
    if not inspect.isfunction(target) and not inspect.ismethod(target):
        target = type(target).__dict__.get("__call__", target)
    target = getattr(target, "__func__", target)
    module = inspect.getmodule(target)
    file = getattr(module, "__file__", None)
    module_sha = _source_sha(module, file)
    h = hashlib.sha256()
    code = getattr(target, "__code__", None)
    if code is not None:
        _digest(code, h)
        _digest(getattr(target, "__defaults__", None), h)
        _digest(tuple(sorted((getattr(target, "__kwdefaults__", None) or {}).items())), h)
        for cell in getattr(target, "__closure__", None) or ():
            with contextlib.suppress(ValueError):
                _digest(cell.cell_contents, h)
    else:
        h.update(repr(type(target)).encode())
    function_sha = h.hexdigest()
    both = json.dumps([module_sha, function_sha])
    return {"reward": name, "module": getattr(module, "__name__", None),
            "file": os.path.abspath(file) if file else None, "module_sha256": module_sha,
            "function_sha256": function_sha,
            "code_id": hashlib.sha256(both.encode()).hexdigest()[:16]}


_SOURCES: dict[int, tuple[object, str | None]] = {}
"""Source hash of each module object seen, read once: what was imported, even if the file
is edited while this process runs (the module in memory is still the old code)."""


def _source_sha(module, file: str | None) -> str | None:
    hit = _SOURCES.get(id(module))
    if hit is not None and hit[0] is module:
        return hit[1]
    sha = None
    if file:
        try:
            with open(file, "rb") as fh:
                sha = hashlib.sha256(fh.read()).hexdigest()
        except OSError:
            sha = None
    _SOURCES[id(module)] = (module, sha)
    return sha


def describe_change(old: dict, new: dict) -> str:
    """What differs between two :func:`code_identity` records, in words."""
    parts = []
    if old.get("file") != new.get("file"):
        parts.append(f"it now comes from {new.get('file')!r} (was {old.get('file')!r})")
    if old.get("module_sha256") != new.get("module_sha256"):
        parts.append(f"the source of module {new.get('module')!r} changed")
    if old.get("function_sha256") != new.get("function_sha256"):
        parts.append("the function's code changed")
    return ", ".join(parts) or "its code changed"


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
        with user_code(spec):
            module = importlib.import_module(module_name)
    except KeyboardInterrupt as exc:
        if not raised_by_code(exc):
            raise
        raise RewardError(f"reward {spec!r}: importing module {module_name!r} failed: "
                          f"{describe_exception(exc)} (raised by the module, not Ctrl-C)"
                          ) from None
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
    check_rng(f"reward {spec!r}: importing module {module_name!r}")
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
    first = [True]

    def call(x, v, V, x_next, v_next, r, dt):
        saved = sys.stdout
        sys.stdout = sys.stderr
        os._exit, os.chdir, os.fchdir = _exit_called, _chdir_called, _fchdir_called  # _guard
        try:
            return fn(x_next, r) if n_args == 2 else fn(x, v, V, x_next, v_next, r, dt)
        except KeyboardInterrupt as exc:
            if not raised_by_code(exc):
                raise
            raise RewardError(
                f"reward {name!r} raised {describe_exception(exc)} (raised by the function, "
                f"not Ctrl-C) at {describe_transition(x, v, V, x_next, v_next)}"
            ) from None
        except (Exception, SystemExit) as exc:
            raise RewardError(
                f"reward {name!r} raised {describe_exception(exc)} at "
                f"{describe_transition(x, v, V, x_next, v_next)}"
            ) from None
        finally:
            os._exit, os.chdir, os.fchdir = _REAL_EXIT, _REAL_CHDIR, _REAL_FCHDIR  # _unguard
            sys.stdout = saved
            if _CWD_BEFORE[0] is not None:
                _back_home(name)

    def score(x: float, v: float, V: float, x_next: float, v_next: float, r: float,
              dt: float) -> float:
        y = call(x, v, V, x_next, v_next, r, dt)
        if type(y) is float:
            out = y
        else:
            out = as_reward(y, name, x, v, V, x_next, v_next)
        if first[0]:
            first[0] = False
            again = call(x, v, V, x_next, v_next, r, dt)
            again = again if type(again) is float else as_reward(again, name, x, v, V,
                                                                 x_next, v_next)
            if again != out and not (again != again and out != out):
                note_random(name, out, again)
        return out

    return score


_RANDOM_NOTED: set[str] = set()


def note_random(name: str, a: float, b: float) -> None:
    """Say once per reward, on stderr, that it gave two values for one transition."""
    if name in _RANDOM_NOTED:
        return
    _RANDOM_NOTED.add(name)
    sys.stderr.write(f"cartpos: warning: reward {name!r} gave {a!r} and then {b!r} for the "
                     "same transition: it is random or keeps state, so its runs cannot be "
                     "reproduced from their seeds\n")


def as_reward(y, name: str, x: float, v: float, V: float, x_next: float,
              v_next: float) -> float:
    """``y`` (a user reward's result) as a float, or :class:`RewardError` saying why not."""
    if isinstance(y, numbers.Real) and not isinstance(y, bool) \
            and type(y).__name__ not in ("bool", "bool_"):
        try:
            return float(y)
        except OverflowError:
            what = (f"an integer of {len(str(abs(int(y))))} digits" if isinstance(y, int)
                    else f"{type(y).__name__} too large")
            raise RewardError(
                f"reward {name!r} returned {what}, too large for a float, at "
                f"{describe_transition(x, v, V, x_next, v_next)}") from None
    if isinstance(y, bool) or type(y).__name__ in ("bool", "bool_"):
        raise RewardError(
            f"reward {name!r} returned the bool {bool(y)!r}, not a number, at "
            f"{describe_transition(x, v, V, x_next, v_next)} (return a float, for example "
            "1.0 if ... else 0.0)")
    text = repr(y)
    text = text if len(text) <= 40 else text[:37] + "..."
    what = "None" if y is None else f"{type(y).__name__} {text}"
    raise RewardError(
        f"reward {name!r} returned {what}, not a number, at "
        f"{describe_transition(x, v, V, x_next, v_next)}"
    )

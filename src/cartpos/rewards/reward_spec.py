"""Reward specs: the strings a config names a reward by, and what they resolve to.

A spec is one of

* a built-in name or the paper's alias: ``quadratic``/``R1``, ``tent``/``R2``,
  ``sparse``/``R3`` (names and aliases are case-insensitive: ``"Sparse"`` is ``sparse``);
* a name given to :func:`register_reward`;
* ``expr:<expression>``: a reward expression (:mod:`cartpos.rewards.expression`);
* ``module:function``: a user function (:mod:`cartpos.rewards.user`).

:func:`canonical_reward` checks a spec and returns its canonical form (a config stores that,
so the alias ``R1`` and ``quadratic``, or two spellings of one expression, give one
``record_id``); :func:`transition_reward` turns any spec into a reward of the whole transition.
"""

from __future__ import annotations

from cartpos.errors import RewardError, UnknownNameError
from cartpos.rewards.builtin import PAPER_NAMES, REWARDS, quadratic, sparse, tent
from cartpos.rewards.expression import canonical_expression, compile_expression
from cartpos.rewards.program import Program
from cartpos.rewards.transition import RewardFn, TransitionFn
from cartpos.rewards.user import arity, check_spec, checked_scorer, load_function

EXPR_PREFIX = "expr:"
"""Prefix of a reward expression spec."""

KINDS: tuple[str, ...] = ("builtin", "expression", "function")
"""What a spec can name: a built-in reward, an expression, a user function."""

_BUILTIN: dict[str, RewardFn] = {"quadratic": quadratic, "tent": tent, "sparse": sparse}
_ALIASES: dict[str, str] = {"r1": "quadratic", "r2": "tent", "r3": "sparse"}
_USER: dict[str, tuple[object, int]] = {}


def register_reward(name: str, fn) -> None:
    """Register a user reward under ``name``.

    ``fn`` is ``fn(x_next, r)`` or ``fn(x, v, V, x_next, v_next, r, dt)`` (see
    :func:`cartpos.rewards.user.arity`).

    Raises
    ------
    UnknownNameError
        If ``name`` is a built-in name or alias, has the form of another spec, or ``fn`` is
        not callable.
    RewardError
        If ``fn`` takes neither 2 nor 7 arguments.
    """
    if name.lower() in _BUILTIN or name.lower() in _ALIASES:
        raise UnknownNameError(f"reward name {name!r} is built in and cannot be replaced")
    if ":" in name or not name.strip():
        raise UnknownNameError(f"reward name {name!r} must be a plain name (no ':')")
    if not callable(fn):
        raise UnknownNameError(f"reward {name!r} must be callable, got {fn!r}")
    _USER[name] = (fn, arity(fn, name))


def canonical_reward(name: str) -> str:
    """Return the canonical form of spec ``name`` (``R1`` -> ``quadratic``, ...), checking it.

    A ``module:function`` is checked for its form only (it is imported when used); an
    expression is parsed and given in its canonical spelling.

    Raises
    ------
    UnknownNameError
        On an unknown name or a malformed ``module:function``.
    ConfigError
        On a bad expression (one line pointing at the offending part).
    """
    if not isinstance(name, str):
        raise UnknownNameError(f"a reward must be a name or spec string, got {name!r}")
    if name.startswith(EXPR_PREFIX):
        return EXPR_PREFIX + canonical_expression(name[len(EXPR_PREFIX):])
    low = name.lower()
    if low in _BUILTIN:
        return low
    key = _ALIASES.get(low, name)
    if key in _BUILTIN or key in _USER:
        return key
    if ":" in key:
        return check_spec(key)
    raise UnknownNameError(
        f"unknown reward {name!r}; allowed: 'quadratic' (R1), 'tent' (R2), 'sparse' (R3), "
        "a registered name, 'expr:<expression>' or 'module:function'"
    )


def reward_kind(name: str) -> str:
    """``"builtin"``, ``"expression"`` or ``"function"`` (see :data:`KINDS`)."""
    key = canonical_reward(name)
    if key in _BUILTIN:
        return "builtin"
    return "expression" if key.startswith(EXPR_PREFIX) else "function"


def reward_label(reward: str, *, bare_expression: bool = False) -> str:
    """A reward spec for people: ``"R3 (sparse)"`` for a paper reward, else the spec itself.

    With ``bare_expression`` an ``expr:`` reward is shown as its expression alone (a
    report's table, where the column says it is a reward).

    Examples
    --------
    >>> reward_label("sparse"), reward_label("expr:-x_next", bare_expression=True)
    ('R3 (sparse)', '-x_next')
    """
    if reward in PAPER_NAMES:
        return f"{PAPER_NAMES[reward]} ({reward})"
    return reward.removeprefix(EXPR_PREFIX) if bare_expression else reward


def reward_code(name: str) -> int:
    """Return the engine code of a built-in reward (index in :data:`REWARDS`), else -1."""
    key = canonical_reward(name)
    return REWARDS.index(key) if key in REWARDS else -1


def reward_program(name: str) -> Program:
    """The compiled program of an ``expr:`` spec."""
    key = canonical_reward(name)
    if not key.startswith(EXPR_PREFIX):
        raise UnknownNameError(f"reward {name!r} is not an expression ('expr:...')")
    return compile_expression(key[len(EXPR_PREFIX):])


def user_function(name: str) -> tuple[object, int]:
    """``(fn, n_args)`` of a registered or ``module:function`` reward (importing it).

    Raises
    ------
    UnknownNameError, RewardError
        If it cannot be loaded or takes neither 2 nor 7 arguments.
    """
    key = canonical_reward(name)
    if key in _USER:
        return _USER[key]
    if key in _BUILTIN or key.startswith(EXPR_PREFIX):
        raise UnknownNameError(f"reward {name!r} is not a user function")
    fn = load_function(key)
    return fn, arity(fn, key)


def get_reward(name: str):
    """Look a reward up by name, alias, ``expr:`` spec or ``"module:function"``.

    Returns
    -------
    callable
        The function as given: ``R(x_next, r)`` for the built-ins and position-only user
        rewards, ``R(x, v, V, x_next, v_next, r, dt)`` for the others (an expression gives
        its program's scorer). :func:`transition_reward` gives every reward the latter form.

    Raises
    ------
    UnknownNameError, RewardError, ConfigError
        If the name is not known, or the module, function or expression is bad.
    """
    key = canonical_reward(name)
    if key in _BUILTIN:
        return _BUILTIN[key]
    if key.startswith(EXPR_PREFIX):
        return reward_program(key).scorer()
    return user_function(key)[0]


def transition_reward(reward) -> TransitionFn:
    """Return the reward ``reward`` as a function of the whole transition.

    Parameters
    ----------
    reward : str or callable
        A spec (see the module notes), or a callable taking 2 or 7 arguments.

    Returns
    -------
    callable
        ``score(x, v, V, x_next, v_next, r, dt) -> float`` (see :data:`TRANSITION_ARGS`).
        A user function's calls are checked (:func:`cartpos.rewards.user.checked_scorer`);
        the built-ins and expressions cannot fail, only give non-finite values, which the
        training loops and rollouts check.
    """
    if not isinstance(reward, str):
        if not callable(reward):
            raise UnknownNameError(f"a reward must be a spec string or callable, got "
                                   f"{reward!r}")
        label = getattr(reward, "__qualname__", repr(reward))
        return checked_scorer(reward, arity(reward, label), label)
    key = canonical_reward(reward)
    if key in _BUILTIN:
        fn = _BUILTIN[key]

        def score(x: float, v: float, V: float, x_next: float, v_next: float, r: float,
                  dt: float) -> float:
            return fn(x_next, r)

        return score
    if key.startswith(EXPR_PREFIX):
        return reward_program(key).scorer()
    fn, n_args = user_function(key)
    return checked_scorer(fn, n_args, key)


def trial_call(reward: str, cart, integrator: str, voltage: float) -> None:
    """Call a user reward once, in Python, before any training or compiling.

    The call is on the cart's first step from the start under ``voltage``, so a reward that
    raises or returns a non-number is refused at once, in one line, whichever engine then
    trains. Built-in rewards and expressions are not called (they cannot fail that way).

    Parameters
    ----------
    reward : str
        The reward spec.
    cart : CartParams
        The cart (start state, target, dt).
    integrator : str
        The integrator of the run.
    voltage : float
        The voltage of the trial step, in V (the run's first action).

    Raises
    ------
    RewardError, UnknownNameError
        If the reward cannot be loaded, takes the wrong arguments, raises or returns a
        non-number.
    """
    if reward_kind(reward) != "function":
        return
    from cartpos.core.dynamics import track_of, transition

    score = transition_reward(reward)
    x, v = cart.x0, cart.v0
    x1, v1, _off = transition(track_of(cart, integrator), x, v, voltage)
    try:
        score(x, v, voltage, x1, v1, cart.target, cart.dt)
    except RewardError as exc:
        raise RewardError(f"{exc} (a trial call before training: the first step from the "
                          f"start with V = {voltage:g})") from None
    from cartpos.rewards.rng_guard import check_rng

    check_rng(f"reward {reward!r}: its trial call")

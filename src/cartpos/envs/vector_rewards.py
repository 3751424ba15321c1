"""Rewards over arrays of transitions (the vector environment) and of one (the single one).

:func:`array_reward` is the one place that decides how a reward spec is scored over a batch:
the built-in rewards have NumPy twins here that perform the scalar functions' operations in
the same order (so each element equals the scalar reward to the bit); an expression runs in
the engine's compiled interpreter over the batch, and a user function (registered or
``module:function``) as the engine's ``cfunc`` of it (:mod:`cartpos.learn.engine.envscore`), so
both give the training kernels' bits at compiled speed. A user function numba cannot compile,
or a plain callable, falls back to a loop over :func:`cartpos.rewards.transition_reward`; so
does any transition where a compiled user function gave a non-finite value (to raise its
error, or give Python's value, as the reference engine does).

:func:`env_array_reward` and :func:`env_reward` add a shaping potential
(:mod:`cartpos.rewards.potential`): ``reward + gamma Phi(x_next, v_next) - Phi(x, v)``, with
``Phi = 0`` once the cart is off the track.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cartpos import rewards
from cartpos.core.dynamics import off_track
from cartpos.rewards import TransitionFn, canonical_reward, transition_reward
from cartpos.rewards.potential import potential_program, shaped_reward

ArrayReward = Callable[..., np.ndarray]
"""``score(x, v, V, x_next, v_next, r, dt) -> rewards``: arrays of shape ``(n,)`` in, ``r``
and ``dt`` scalars (see :data:`cartpos.rewards.TRANSITION_ARGS`)."""


def quadratic(x: np.ndarray, r: float) -> np.ndarray:
    """R1 over an array: :func:`cartpos.rewards.quadratic` is already elementwise."""
    return rewards.quadratic(x, r)


def tent(x: np.ndarray, r: float) -> np.ndarray:
    """R2 over an array, in the operations of :func:`cartpos.rewards.tent`."""
    inside = (r / 2.0 < x) & (x < 3.0 * r / 2.0)
    return np.where(inside, r / 2.0 - np.abs(x - r), 0.0)


def sparse(x: np.ndarray, r: float) -> np.ndarray:
    """R3 over an array, in the comparisons of :func:`cartpos.rewards.sparse`."""
    near = (r - 0.1 < x) & (x < r + 0.1)
    band = ((r - 1.0 <= x) & (x <= r - 0.1)) | ((r + 0.1 <= x) & (x <= r + 1.0))
    return np.where(near, 5.0, np.where(band, 1.0, 0.0))


BUILTIN_ARRAY_REWARDS: dict[str, Callable[[np.ndarray, float], np.ndarray]] = {
    "quadratic": quadratic, "tent": tent, "sparse": sparse,
}
"""Array twins of the built-in position rewards, keyed by canonical name."""


def _position_reward(fn: Callable[[np.ndarray, float], np.ndarray]) -> ArrayReward:
    def score(x, v, V, x_next, v_next, r, dt):
        return np.asarray(fn(x_next, r), dtype=np.float64)

    return score


def _scalar_loop(scalar: TransitionFn) -> ArrayReward:
    def score(x, v, V, x_next, v_next, r, dt):
        cols = [np.asarray(a, dtype=np.float64).tolist() for a in (x, v, V, x_next, v_next)]
        return np.array([float(scalar(*t, r, dt)) for t in zip(*cols, strict=True)],
                        dtype=np.float64)

    return score


def _columns(*arrays) -> list[np.ndarray]:
    return [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in arrays]


def _kernel_reward(program, potential, gamma: float = 0.0, x_min: float = 0.0,
                   x_max: float = 0.0, base: ArrayReward | None = None) -> ArrayReward:
    """The reward program and/or the potential as one compiled kernel over the batch."""
    from cartpos.learn.engine.envscore import shaped_kernel

    kernel = shaped_kernel(program, potential)

    def score(x, v, V, x_next, v_next, r, dt):
        cols = _columns(x, v, V, x_next, v_next)
        out = np.empty(cols[0].size)
        rew = out if base is None else \
            np.ascontiguousarray(base(x, v, V, x_next, v_next, r, dt), dtype=np.float64)
        kernel(*cols, float(r), float(dt), gamma, x_min, x_max, rew, out)
        return out

    return score


def _program_reward(program) -> ArrayReward:
    return _kernel_reward(program, None)


def _function_reward(ufn, scalar: TransitionFn) -> ArrayReward:
    from cartpos.learn.engine.envscore import function_batch

    def score(x, v, V, x_next, v_next, r, dt):
        cols = _columns(x, v, V, x_next, v_next)
        out = np.empty(cols[0].size)
        if function_batch(ufn, *cols, float(r), float(dt), out):
            for j in np.flatnonzero(~np.isfinite(out)).tolist():  # raise, or agree, as Python
                out[j] = float(scalar(*(float(c[j]) for c in cols), r, dt))
        return out

    return score


def _compiled_function(spec: str):
    """The engine's ``cfunc`` of a user reward spec, or None if numba cannot compile it."""
    from cartpos.learn.engine.user_cfunc import compiled_reward

    return compiled_reward(spec)[0]


def array_reward(spec) -> ArrayReward:
    """Return reward ``spec`` as a function over arrays of transitions.

    Parameters
    ----------
    spec : str or callable
        Anything :func:`cartpos.rewards.transition_reward` accepts.

    Returns
    -------
    callable
        ``score(x, v, V, x_next, v_next, r, dt) -> numpy.ndarray`` (float64, one reward per
        transition), equal element by element to ``transition_reward(spec)``.
    """
    if isinstance(spec, str):
        key = canonical_reward(spec)
        if key in BUILTIN_ARRAY_REWARDS:
            return _position_reward(BUILTIN_ARRAY_REWARDS[key])
        kind = rewards.reward_kind(key)
        if kind == "expression":
            return _program_reward(rewards.reward_program(key))
        if kind == "function":
            ufn = _compiled_function(key)
            if ufn is not None:
                return _function_reward(ufn, transition_reward(key))
    return _scalar_loop(transition_reward(spec))


def env_array_reward(spec, potential: str | None, gamma: float, x_min: float,
                     x_max: float) -> ArrayReward:
    """:func:`array_reward` of ``spec``, shaped by ``potential`` if one is given.

    Parameters
    ----------
    spec : str or callable
        The reward.
    potential : str or None
        A potential ``Phi(x, v)`` (:mod:`cartpos.rewards.potential`), or None / ``""``.
    gamma : float
        The discount of the shaping term.
    x_min, x_max : float
        The track (m): ``Phi = 0`` at a next state off it (terminal).
    """
    if not potential:
        return array_reward(spec)
    pprog = potential_program(potential)
    if isinstance(spec, str) and rewards.reward_kind(spec) == "expression":
        return _kernel_reward(rewards.reward_program(spec), pprog, gamma, x_min, x_max)
    return _kernel_reward(None, pprog, gamma, x_min, x_max, base=array_reward(spec))


def env_reward(spec, potential: str | None, gamma: float, x_min: float,
               x_max: float) -> TransitionFn:
    """The reward of one transition for the single environment (see :func:`env_array_reward`).

    A built-in reward is its Python function; an expression runs in the compiled interpreter
    and a user function as its ``cfunc`` (falling back to Python for a non-finite value, or
    if numba cannot compile it), so the single and the vector environment agree to the bit.
    """
    scalar = transition_reward(spec)
    compiled: TransitionFn | None = None
    if isinstance(spec, str) and rewards.reward_kind(spec) == "expression":
        from cartpos.learn.engine.envscore import as_arrays, program_one

        code, image = as_arrays(rewards.reward_program(spec))
        regs = image.copy()

        def compiled(x, v, V, x_next, v_next, r, dt):
            return program_one(code, regs, x, v, V, x_next, v_next, r, dt)
    elif isinstance(spec, str) and rewards.reward_kind(spec) == "function":
        ufn = _compiled_function(spec)
        if ufn is not None:
            call = ufn.ctypes

            def compiled(x, v, V, x_next, v_next, r, dt):
                y = call(x, v, V, x_next, v_next, r, dt)
                return y if math.isfinite(y) else float(scalar(x, v, V, x_next, v_next, r, dt))
    base = scalar if compiled is None else compiled
    if not potential:
        return base
    from cartpos.learn.engine.envscore import as_arrays, program_one

    pcode, pimage = as_arrays(potential_program(potential))
    pregs = pimage.copy()

    def shaped(x, v, V, x_next, v_next, r, dt):
        rt = float(base(x, v, V, x_next, v_next, r, dt))
        ps = program_one(pcode, pregs, x, v, 0.0, 0.0, 0.0, r, dt)
        pn = 0.0 if off_track(x_next, x_min, x_max) else \
            program_one(pcode, pregs, x_next, v_next, 0.0, 0.0, 0.0, r, dt)
        return shaped_reward(rt, gamma, ps, pn)

    return shaped


"""Compiled reward evaluation for the environments: the engine's own evaluator over a batch.

The environments (:mod:`cartpos.env`, :mod:`cartpos.vector_env`) score expression rewards,
user functions and shaping potentials with these kernels (through
:mod:`cartpos.vector_rewards`), so they run at compiled speed and give the bits the training
kernels give: the same compiled interpreter (:func:`cartpos.rewards.program.run_prologue` /
:func:`~cartpos.rewards.program.run_body`), the same ``cfunc`` of a user function
(:func:`cartpos.engine.user.compiled_reward`), the same
:func:`cartpos.rewards.potential.shaped_reward`. Each kernel loops over ``n`` transitions and
writes into ``out``; ``r`` and ``dt`` are scalars.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cartpos.engine.jitted import run_body, run_prologue, shaped_reward


@njit(cache=True)
def program_batch(code, image, x, v, V, x_next, v_next, r, dt, out):
    """``out[j]`` = the program ``code`` (registers ``image``) on transition ``j``."""
    regs = image.copy()
    run_prologue(code, regs, r, dt)
    for j in range(x.size):
        out[j] = run_body(code, regs, x[j], v[j], V[j], x_next[j], v_next[j])


@njit(cache=True)
def program_one(code, regs, x, v, V, x_next, v_next, r, dt):
    """The program on one transition (``regs``: a scratch copy of its image)."""
    run_prologue(code, regs, r, dt)
    return run_body(code, regs, x, v, V, x_next, v_next)


@njit(cache=True)
def function_batch(ufn, x, v, V, x_next, v_next, r, dt, out):
    """``out[j]`` = the compiled user reward ``ufn`` on transition ``j``."""
    for j in range(x.size):
        out[j] = ufn(x[j], v[j], V[j], x_next[j], v_next[j], r, dt)


@njit(cache=True)
def shape_batch(code, image, gamma, x_min, x_max, x, v, x_next, v_next, r, dt, reward, out):
    """``out[j]`` = ``reward[j] + gamma Phi(s'_j) - Phi(s_j)``, ``Phi(s') = 0`` off the track."""
    regs = image.copy()
    run_prologue(code, regs, r, dt)
    for j in range(x.size):
        ps = run_body(code, regs, x[j], v[j], 0.0, 0.0, 0.0)
        pn = 0.0
        if not (x_next[j] < x_min or x_next[j] > x_max):
            pn = run_body(code, regs, x_next[j], v_next[j], 0.0, 0.0, 0.0)
        out[j] = shaped_reward(reward[j], gamma, ps, pn)


def as_arrays(program) -> tuple[np.ndarray, np.ndarray]:
    """``(code, image)`` of a :class:`~cartpos.rewards.Program` as the kernels take them."""
    return np.array(program.code, np.int64), np.array(program.image, np.float64)

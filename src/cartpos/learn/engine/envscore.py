"""Compiled reward evaluation for the environments: the engine's own evaluator over a batch.

The environments (:mod:`cartpos.envs.env`, :mod:`cartpos.envs.vector_env`) score expression rewards,
user functions and shaping potentials with these kernels (through
:mod:`cartpos.envs.vector_rewards`), so they run at compiled speed and give the bits the training
kernels give: the interpreter's own operations (:func:`cartpos.rewards.program.apply_op`,
written out straight-line per program by :func:`shaped_kernel`, or the compiled interpreter
itself for one transition, :func:`program_one`), the same ``cfunc`` of a user function
(:func:`cartpos.learn.engine.user_cfunc.compiled_reward`), the same
:func:`cartpos.rewards.potential.shaped_reward`. Each batch kernel loops over ``n``
transitions and writes into ``out``; ``r`` and ``dt`` are scalars.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cartpos.learn.engine.jitted import off_track, run_body, run_prologue, shaped_reward


@njit(cache=True)
def program_one(code, regs, x, v, V, x_next, v_next, r, dt):
    """The program on one transition (``regs``: a scratch copy of its image)."""
    run_prologue(code, regs, r, dt)
    return run_body(code, regs, x, v, V, x_next, v_next)


@njit(cache=True)
def function_batch(ufn, x, v, V, x_next, v_next, r, dt, out):
    """``out[j]`` = the compiled user reward ``ufn`` on transition ``j``.

    Returns how many of them are not finite (the caller then asks Python about those).
    """
    bad = 0
    for j in range(x.size):
        y = ufn(x[j], v[j], V[j], x_next[j], v_next[j], r, dt)
        out[j] = y
        if not np.isfinite(y):
            bad += 1
    return bad


_SOURCES: dict[tuple, object] = {}


def _namer(program, prefix: str, args: list[str], shared: str, consts: str):
    """Source names of a program's registers (for :func:`_lines`).

    Transition ``args``, constants ``consts[i]``, and instruction ``k`` as ``{shared}{k}`` in
    the prologue (run once, before the loop) or ``{prefix}{k}`` after it.
    """
    from cartpos.rewards.program import N_ARGS

    first, n_pro = program.code[1], program.code[3]

    def name(reg: int) -> str:
        if reg < N_ARGS:
            return args[reg]
        if reg < first:
            return f"{consts}[{reg - N_ARGS}]"
        k = reg - first
        return f"{shared if k < n_pro else prefix}{k}"

    return name


def _lines(program, name, target: str, lo: int, hi: int) -> list[str]:
    """Straight-line source of instructions ``lo .. hi - 1`` of ``program``.

    Instruction ``k`` is ``name(k) = apply_op(op, a, b, n)`` (or ``apply_op3``) with named
    operands: exactly the operations :func:`~cartpos.rewards.program.run_range` performs, in
    its order, so the same bits.
    """
    from cartpos.rewards.program import HEADER, OP_SELECT, WIDTH

    first = program.code[1]
    out = []
    for k in range(lo, hi):
        op, a, b, c = program.code[HEADER + WIDTH * k:HEADER + WIDTH * (k + 1)]
        lhs = name(first + k)
        if op >= OP_SELECT:
            out.append(f"{lhs} = apply_op3({op}, {name(a)}, {name(b)}, {name(c)})")
        else:
            out.append(f"{lhs} = apply_op({op}, {name(a)}, {name(b)}, {c})")
    out.append(f"{target} = {name(program.code[2])}")
    return out


def shaped_kernel(reward, potential):
    """A compiled batch kernel of the reward program ``reward`` and the potential ``potential``.

    ``kernel(x, v, V, x_next, v_next, r, dt, gamma, x_min, x_max, base, out)`` writes the
    (shaped) reward of every transition into ``out``; with ``reward`` None it reads the base
    rewards from ``base``, with ``potential`` None it does not shape. The programs are
    written out as straight-line calls of the interpreter's own operations
    (:func:`~cartpos.rewards.program.apply_op`, inlined and specialised by numba), so the
    kernel gives the interpreter's bits without its dispatch. Compiled once per pair and
    process when the environment is built (seconds; not cached on disk).
    """
    key = (None if reward is None else reward.text, None if potential is None else potential.text)
    if key in _SOURCES:
        return _SOURCES[key]
    from cartpos.learn.engine.jitted import jit_same
    from cartpos.rewards import program as P

    now = ["xj", "vj", "Vj", "xnj", "vnj", "r", "dt"]
    src = ["def kernel(x, v, V, x_next, v_next, r, dt, gamma, x_min, x_max, base, out):"]
    body = ["for j in range(x.size):", "    xj = x[j]", "    vj = v[j]", "    Vj = V[j]",
            "    xnj = x_next[j]", "    vnj = v_next[j]"]
    glb = {"apply_op": jit_same(P.apply_op), "apply_op3": jit_same(P.apply_op3),
           "shaped_reward": shaped_reward, "off_track": off_track}
    pre: list[str] = []
    if reward is None:
        body.append("    rt = base[j]")
    else:
        glb["KR"] = tuple(reward.image[P.N_ARGS:reward.code[1]])
        name = _namer(reward, "r", now, "q", "KR")
        pre += _lines(reward, name, "_unused_r", 0, reward.n_prologue)[:-1]
        body += ["    " + ln for ln in _lines(reward, name, "rt", reward.n_prologue,
                                               reward.n_instructions)]
    if potential is None:
        body.append("    out[j] = rt")
    else:
        glb["KP"] = tuple(potential.image[P.N_ARGS:potential.code[1]])
        here = ["xj", "vj", "0.0", "0.0", "0.0", "r", "dt"]
        there = ["xnj", "vnj", "0.0", "0.0", "0.0", "r", "dt"]
        n_pro, n = potential.n_prologue, potential.n_instructions
        pre += _lines(potential, _namer(potential, "s", here, "p", "KP"), "_unused_p", 0,
                      n_pro)[:-1]
        body += ["    " + ln for ln in _lines(potential, _namer(potential, "s", here, "p", "KP"),
                                               "ps", n_pro, n)]
        body += ["    pn = 0.0", "    if not off_track(xnj, x_min, x_max):"]
        body += ["        " + ln for ln in _lines(potential, _namer(potential, "n", there, "p",
                                                                    "KP"), "pn", n_pro, n)]
        body.append("    out[j] = shaped_reward(rt, gamma, ps, pn)")
    text = "\n".join(src + ["    " + ln for ln in pre + body]) + "\n"
    namespace: dict = {}
    exec(compile(text, f"<cartpos reward kernel {key!r}>", "exec"), glb, namespace)
    kernel = njit(cache=False, error_model="numpy")(namespace["kernel"])
    _SOURCES[key] = kernel
    return kernel


def as_arrays(program) -> tuple[np.ndarray, np.ndarray]:
    """``(code, image)`` of a :class:`~cartpos.rewards.Program` as the kernels take them."""
    return np.array(program.code, np.int64), np.array(program.image, np.float64)

"""Potential-based reward shaping (Ng, Harada and Russell, 1999).

A *potential* is an expression ``Phi(x, v)`` of the state (names ``x``, ``v`` and the target
``r``, with every function and constant of :mod:`cartpos.rewards.expression`), for example
``-abs(x - r)``. Added to any reward (built-in, expression or user function), it gives the
shaped reward of a transition ``s -> s'``

    ``F = R(s, V, s') + gamma * Phi(s') - Phi(s)``,

with ``gamma`` the run's discount and ``Phi(s') = 0`` when ``s'`` is terminal (the cart left
the track). Ng, Harada and Russell ("Policy invariance under reward transformations: theory
and application to reward shaping", ICML 1999) prove that shaping of this form, and only of
this form, leaves the optimal policies of every MDP unchanged: the discounted return of any
episode changes by ``gamma^T Phi(s_T) - Phi(s_0)`` (cut at the horizon ``T``) or by
``-Phi(s_0)`` (ended in a terminal state), which no choice of actions after ``s_0`` can
alter, so the agent may learn faster but cannot be led to a different optimum. A hand-written
"progress bonus" that is not of this form, or one that forgets ``Phi = 0`` at the terminal
state, can change what is optimal (leaving the track early may become attractive).

Both engines compute :func:`shaped_reward` (the compiled engine its numba twin) on the
potential's program (:func:`potential_program`), so they agree to the bit. The run's records
keep the base reward (its learning curve and greedy rewards are those of the reward itself,
so shaped and unshaped runs compare on the task's own reward); only the Q-learning update
sees the shaped one.
"""

from __future__ import annotations

from collections.abc import Callable

from cartpos.errors import ConfigError
from cartpos.rewards.expression import canonical_expression, compile_expression
from cartpos.rewards.program import Program

POTENTIAL_NAMES: tuple[str, ...] = ("x", "v", "r")
"""The names a potential may use: the state (m, m/s) and the target (m)."""

WHAT = "potential"
"""What a potential is called in messages."""


def canonical_potential(text) -> str:
    """The canonical spelling of a potential (``""`` for none), checking it.

    Raises
    ------
    ConfigError
        One line naming the potential and what is wrong with it.

    Examples
    --------
    >>> canonical_potential("-abs(x-r)")
    '-abs(x - r)'
    >>> canonical_potential(None)
    ''
    """
    if text is None or (isinstance(text, str) and not text.strip()):
        return ""
    if not isinstance(text, str):
        raise ConfigError(f"a potential must be an expression string, got {text!r}")
    return canonical_expression(text, POTENTIAL_NAMES, WHAT)


def potential_program(text: str) -> Program:
    """The compiled program of a potential (registers as a reward expression's)."""
    return compile_expression(canonical_potential(text), POTENTIAL_NAMES, WHAT)


def potential_function(text: str) -> Callable[[float, float, float, float], float]:
    """``phi(x, v, r, dt) -> float``: the potential evaluated by the programs' interpreter.

    Each function owns its registers: use one per thread.
    """
    score = potential_program(text).scorer()

    def phi(x: float, v: float, r: float, dt: float) -> float:
        return score(x, v, 0.0, 0.0, 0.0, r, dt)

    return phi


def shaped_reward(reward: float, gamma: float, phi: float, phi_next: float) -> float:
    """``reward + gamma * phi_next - phi``, in this order (numba compiles this very function).

    ``phi_next`` must be 0.0 for a terminal next state.
    """
    return reward + gamma * phi_next - phi

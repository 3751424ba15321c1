"""What both engines check at every step, and the one-line errors they give.

Training, the greedy rollout and every rollout stop at the first transition where

* the state after the step is not finite (:data:`STATE`; for example ``beta = 1e308``);
* the reward is not finite (:data:`REWARD`; a NaN reward would otherwise vanish into a
  total), or the round's total reward overflows (:data:`TOTAL`);
* the Q-value update is not finite (:data:`QVALUE`; rewards too large for the discount);
* a state key to be stored lies beyond +-2^62 (:data:`KEY`; velocity bins too narrow for the
  velocities met: :mod:`cartpos.core.keying`).

The reference loop raises the error where it happens; the compiled engine records the kind,
the phase (:data:`TRAINING`, :data:`GREEDY`, ``EVAL + j`` for eval cart ``j``), the round,
the step and the transition, and :mod:`cartpos.learn.engine.batch` raises the same error with the
same text. Checks run in the order state, reward, total, key, Q-value.
"""

from __future__ import annotations

from cartpos.errors import NonFiniteError
from cartpos.rewards.transition import describe_transition

STATE, REWARD, QVALUE, KEY, TOTAL = 1, 2, 3, 4, 5
"""Kinds of failed check (0: none)."""

POTENTIAL, SHAPED = 6, 7
"""Kinds of failed check of a shaped run (:mod:`cartpos.rewards.potential`): the potential of
the state before or after the step is not finite, or the shaped reward is not. Checked after
the total, before the key."""

TRAINING, GREEDY, EVAL = 0, 1, 2
"""Phases of a run: training rounds, the greedy rollout, rollouts on eval cart ``j``
(phase ``EVAL + j``)."""


def training_where(seed: int, rnd: int, rounds: int, step: int) -> str:
    """Where a training transition happened: 0-based global round ``rnd``, 1-based ``step``."""
    return (f"training seed {seed}, sample {rnd // rounds + 1}, round {rnd % rounds + 1}, "
            f"step {step}")


def greedy_label(seed: int, cart: tuple[float, float] | None = None) -> str:
    """Label of a run's greedy rollout (on its own cart, or on eval cart ``(alpha, beta)``)."""
    if cart is None:
        return f"the greedy rollout of seed {seed}"
    return f"the greedy rollout of seed {seed} on alpha={cart[0]:g}, beta={cart[1]:g}"


def rollout_where(label: str, step: int) -> str:
    """Where a rollout transition happened (1-based ``step``)."""
    return f"{label}, step {step}"


def transition_error(kind: int, where: str, value: float, x: float, v: float, V: float,
                     x_next: float, v_next: float, *, reward: str = "",
                     state: str = "", potential: str = "") -> NonFiniteError:
    """The error of a failed check of ``kind`` (see the module notes).

    Parameters
    ----------
    kind : int
        :data:`STATE`, :data:`REWARD`, :data:`TOTAL`, :data:`QVALUE` or :data:`KEY`.
    where : str
        From :func:`training_where` or :func:`rollout_where`.
    value : float
        The reward, total or Q-value that failed (unused for STATE and KEY).
    x, v, V, x_next, v_next : float
        The transition.
    reward, state, potential : str
        The reward spec, the state keying and the potential, for the message.
    """
    at = f"{describe_transition(x, v, V, x_next, v_next)} ({where})"
    if kind == STATE:
        return NonFiniteError(f"the cart state is not finite after the step {at}; the cart "
                              "parameters (alpha, beta, dt) or the voltages overflow it")
    if kind == REWARD:
        return NonFiniteError(f"reward {reward!r} is {value!r} at {at}; a reward must be a "
                              "finite number")
    if kind == TOTAL:
        return NonFiniteError(f"the round's total reward reached {value!r} at {at}; the "
                              f"rewards of {reward!r} are too large in magnitude")
    if kind == POTENTIAL:
        return NonFiniteError(f"potential {potential!r} is {value!r} at the state before or "
                              f"after the step {at}; a potential must be finite on the track")
    if kind == SHAPED:
        return NonFiniteError(f"the shaped reward of {reward!r} with potential {potential!r} is "
                              f"{value!r} at {at}; the reward or the potential is too large "
                              "in magnitude")
    if kind == QVALUE:
        return NonFiniteError(f"the Q-value update is {value!r} at {at}; the rewards are too "
                              "large in magnitude for a float Q-table")
    assert kind == KEY, kind
    return NonFiniteError(f"the state key of the step {at} lies beyond the 64-bit key range "
                          f"(+-2^62) with state keying {state!r}; use wider bins")

"""The kernels' record of a failed check, turned into the error the reference raises.

A kernel that meets a non-finite state, reward or Q-value, or a bin key out of range, records
``kind, phase, round, step`` and the transition (:mod:`cartpos.learn.engine.kernels`).
:func:`kernel_error` gives the very error, with the very text, that
:func:`cartpos.learn.qlearning.train_reference` (or the rollout of the greedy policy) raises at
that transition. A user function that failed in compiled code (the kernel sees NaN) is called
once more in Python at that transition, so its exception is reported as the reference reports
it.
"""

from __future__ import annotations

import math

import numpy as np

from cartpos.errors import CartposError, RewardError
from cartpos.learn.finite_checks import (
    EVAL,
    GREEDY,
    REWARD,
    TRAINING,
    greedy_label,
    rollout_where,
    training_where,
    transition_error,
)
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import describe_transition, reward_kind, transition_reward


def kernel_error(config: TrainConfig, errs: np.ndarray, errv: np.ndarray,
                 carts: np.ndarray | None) -> CartposError:
    """The error of run ``config`` from its rows of the kernels' ``errs`` and ``errv``.

    Parameters
    ----------
    config : TrainConfig
        The run.
    errs : numpy.ndarray
        ``kind, phase, round, step`` (``kind != 0``).
    errv : numpy.ndarray
        ``x, v, V, x_next, v_next, value``.
    carts : numpy.ndarray or None
        The batch's eval carts ``(alpha, beta)``.
    """
    kind, phase, rnd, step = (int(e) for e in errs)
    x, v, V, xn, vn, value = (float(e) for e in errv)
    if phase == TRAINING:
        where = training_where(config.seed, rnd, config.rounds, step)
    elif phase == GREEDY:
        where = rollout_where(greedy_label(config.seed), step)
    else:
        cart = carts[phase - EVAL]
        where = rollout_where(greedy_label(config.seed, (float(cart[0]), float(cart[1]))),
                              step)
    if kind == REWARD and reward_kind(config.reward) == "function":
        score = transition_reward(config.reward)
        try:
            y = score(x, v, V, xn, vn, config.target, config.dt)
        except RewardError as exc:
            return RewardError(f"{exc} ({where})")
        if math.isfinite(y):
            return RewardError(
                f"reward {config.reward!r} gave {value!r} in the compiled engine but {y!r} in "
                f"Python at {describe_transition(x, v, V, xn, vn)} ({where}); train it with "
                "the reference engine"
            )
        value = y
    return transition_error(kind, where, value, x, v, V, xn, vn, reward=config.reward,
                            state=config.state, potential=config.potential)

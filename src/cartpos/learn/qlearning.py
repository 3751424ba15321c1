"""Tabular Q-learning as the paper describes it: the reference implementation.

Algorithm (one run)
-------------------
* ``Q`` starts at 0; a state's row is created, all zeros, the first time the state is seen.
* Action choice at global step ``t`` (counted over all rounds): draw ``u ~ Uniform[0, 1)``;
  if ``u > eps[t]`` act greedily, otherwise take a uniformly random action. Greedy ties go
  to the lowest action index (``numpy.argmax``), so an unseen state applies ``voltages[0]``.
  When ``eps[t] == 0`` the agent is greedy and nothing is drawn.
* After the step, with reward ``r_t`` of the transition (see :mod:`cartpos.rewards`):
  ``Q[s, a] += lr (r_t + gamma max_a' Q[s', a'] - Q[s, a])``; a step that leaves the bounds
  is terminal and does not bootstrap (its target is ``r_t``); a round cut at ``steps``
  (truncation) does bootstrap.
* With a shaping potential (``config.potential``, :mod:`cartpos.rewards.potential`) the update
  uses ``r_t + gamma Phi(s') - Phi(s)`` instead of ``r_t`` (``Phi(s') = 0`` when ``s'`` left
  the bounds); the round totals and the greedy rollout keep the base reward ``r_t``.
* Every step is checked (:mod:`cartpos.learn.finite_checks`): a state, reward, round total or
  Q-value
  that is not finite, or a bin key out of range, stops the run with a one-line error.

Randomness
----------
The run's seed feeds a ``numpy.random.SeedSequence`` spawning two generators: one draws the
exploration uniforms ``u[t]``, the other the random action indices ``a[t]``, both for every
step ``t`` at which ``eps[t] > 0``. Indexing them by ``t`` (not by how often they were used)
is what lets the compiled engine consume exactly the same numbers.

Implementation variants (:class:`~cartpos.learn.train_config.TrainConfig` fields)
---------------------------------------------------------------------
The paper leaves some details of its code unstated; each is a switch whose default is what the
text says, or the only reading of it that needs no extra assumption:

* ``ties``: ``first`` (default; an ``argmax`` that returns the first maximum, as ``numpy``'s and
  Python's do: the text says only ``argmax_a Q(s_t, a)``), ``last``, or ``random``: uniformly
  among the tied actions, with the draw of global step ``t`` ``mix64(tie_key(seed) + t) % m``
  for ``m`` tied actions (:func:`tie_key`: a third child of the run's ``SeedSequence``; the
  validation rollout's step ``k`` uses ``t = samples rounds steps + k``).
* ``reward_of``: ``reached`` (default; the text's ``R(x)`` scored on ``s_{t+1}``, the state the
  update moves to) or ``left`` (the reward is computed with the state left, ``s_t``, as its
  next state).
* ``on_leave``: ``terminal`` (default; leaving the bounds ends the round, so the target is
  ``r_t``) or ``bootstrap`` (``r_t + gamma max Q(s', .)`` of the state outside, its row created
  as any other's). ``on_cut``: the last step of a round cut at ``steps`` bootstraps (``bootstrap``,
  the default: the round is cut by a clock, not by the cart) or is ``terminal``.
* ``q_init``: every entry starts at this value (default 0, "initialized to 0").
* ``eps_clock``: epsilon counts steps (``step``, the default: "after every time step"),
  rounds (``round``) or samples (``sample``; :func:`cartpos.core.schedules.clock_schedule`);
  under the last two the draws are indexed by the slot ``j = round * steps + k`` instead of ``t``.
* ``bounds_check``: ``after`` (default) the reward: a leaving step is rewarded, added to the
  total and updated; ``before``: it ends the round with none of those.
* State keys rounded to 0.1 m or 1 m are the keyings ``round:0.1`` / ``round:1``
  (:mod:`cartpos.core.keying`), the action set without 0 V is ``voltages``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from cartpos.core.dynamics import off_track, track_of, transition
from cartpos.core.keying import Keying, key_in_range, state_key
from cartpos.core.schedules import clock_schedule, epsilon_schedule
from cartpos.errors import RewardError
from cartpos.learn import greedy
from cartpos.learn.finite_checks import (
    KEY,
    POTENTIAL,
    QVALUE,
    REWARD,
    SHAPED,
    STATE,
    TOTAL,
    greedy_label,
    training_where,
    transition_error,
)
from cartpos.learn.greedy import row_argmax, tie_pick
from cartpos.learn.train_config import TrainConfig, variant_codes
from cartpos.learn.trajectory import Rollout, rollout
from cartpos.rewards import transition_reward, trial_call
from cartpos.rewards.potential import potential_function, shaped_reward

__all__ = ["GreedyPolicy", "Rollout", "TrainResult", "draw_exploration", "exploration_arrays",
           "exploration_schedule", "exploration_seeds", "mix64", "pick_action", "tie_key",
           "train_reference"]

_M64 = (1 << 64) - 1


def mix64(z: int) -> int:
    """SplitMix64's output function of ``z`` (mod 2^64): a counter-based random ``uint64``.

    :func:`cartpos.learn.greedy.mix64`, the source the compiled engine compiles, on an int.
    """
    with np.errstate(over="ignore"):  # uint64 arithmetic wraps modulo 2^64 by design
        return int(greedy.mix64(np.uint64(z & _M64)))


def tie_key(seed: int) -> int:
    """The run's key of random tie-breaking: a ``uint64`` from child 2 of ``SeedSequence(seed)``.

    Children 0 and 1 are the exploration streams (:func:`draw_exploration`), unchanged by it.
    """
    child = np.random.SeedSequence(seed).spawn(3)[2]
    return int(child.generate_state(1, dtype=np.uint64)[0])


def pick_action(row: list[float], ties: int, key: int, counter: int) -> int:
    """The greedy action of a Q-table row under tie rule ``ties`` (0 first, 1 last, 2 random).

    ``key`` and ``counter`` (the global step) give the random rule's draw:
    ``mix64(key + counter) % m`` picks among the ``m`` tied actions in index order. The rules
    are :mod:`cartpos.learn.greedy`, the source the compiled engine compiles.
    """
    if ties == 0:
        return row_argmax(row, 0, len(row))
    with np.errstate(over="ignore"):  # uint64 arithmetic wraps modulo 2^64 by design
        return int(tie_pick(row, 0, len(row), ties, np.uint64(key & _M64), counter))


def exploration_arrays(config: TrainConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(eps, u, a)`` for a run: the schedule and the random draws it needs.

    Returns
    -------
    eps : numpy.ndarray
        ``float64`` epsilon of every global step up to the last one with ``eps > 0``.
    u : numpy.ndarray
        ``float64`` uniforms in ``[0, 1)``, one per entry of ``eps``.
    a : numpy.ndarray
        ``int32`` random action indices in ``[0, len(voltages))``, one per entry of ``eps``.
    """
    eps = exploration_schedule(config)
    u, a = draw_exploration(config.seed, eps.size, len(config.voltages))
    return eps, u, a


def exploration_schedule(config: TrainConfig) -> np.ndarray:
    """Return ``eps[t]`` up to the last step of the run at which it is positive.

    Under a ``round`` or ``sample`` clock (``config.eps_clock``), ``eps[j]`` of every slot
    ``j = round * steps + k`` instead (:func:`cartpos.core.schedules.clock_schedule`).
    """
    if config.eps_clock == "step":
        eps = epsilon_schedule(
            config.schedule, config.max_steps, eps0=config.epsilon0, n_train=config.n_train,
            eps_min=config.eps_min,
        )
    else:
        eps = clock_schedule(config.schedule, config.eps_clock, config.samples, config.rounds,
                             config.steps, eps0=config.epsilon0, n_train=config.n_train,
                             eps_min=config.eps_min)
    positive = np.flatnonzero(eps > 0.0)
    n = int(positive[-1]) + 1 if positive.size else 0
    return np.ascontiguousarray(eps[:n])


UNIFORM_CHILD, ACTION_CHILD = 0, 1
"""The children of ``SeedSequence(seed)`` that draw a run's exploration uniforms and actions:
the one place that says so (:func:`exploration_seeds`, and the compiled engine's
:func:`cartpos.learn.engine.draws.exploration_words`)."""


def exploration_seeds(seed: int) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    """The run's two exploration streams' seeds: ``(uniforms, actions)``."""
    children = np.random.SeedSequence(seed).spawn(2)
    return children[UNIFORM_CHILD], children[ACTION_CHILD]


def draw_exploration(seed: int, n: int, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``n`` exploration uniforms and ``n`` random actions from ``seed``.

    Two generators are spawned from ``SeedSequence(seed)``: child 0 draws the uniforms, child
    1 the actions, so changing the action count leaves the uniforms unchanged.
    """
    ss_u, ss_a = exploration_seeds(seed)
    u = np.random.Generator(np.random.PCG64(ss_u)).random(n)
    a = np.random.Generator(np.random.PCG64(ss_a)).integers(0, n_actions, size=n, dtype=np.int32)
    return u, a


@dataclass
class TrainResult:
    """Everything one training run produced.

    Attributes
    ----------
    config : TrainConfig
        The run's configuration.
    learning_curve : numpy.ndarray
        Mean total reward of the rounds of each sample, shape ``(samples,)``.
    round_totals : numpy.ndarray
        Total reward of every round, shape ``(samples * rounds,)``.
    round_lengths : numpy.ndarray
        Steps taken in every round (``int32``).
    positions, velocities : numpy.ndarray
        Every round's trajectory, shape ``(samples * rounds, steps + 1)``, NaN after its end.
    voltages : numpy.ndarray
        Every round's voltages, shape ``(samples * rounds, steps)``, NaN after its end.
    q : numpy.ndarray
        The final Q-table, shape ``(n_states, n_actions)``, rows in order of first visit.
    keys : numpy.ndarray
        ``int64`` key pairs of the rows, shape ``(n_states, 2)`` (see
        :mod:`cartpos.core.keying`).
    greedy : Rollout
        The validation rollout: epsilon 0, no learning, from rest at ``x0``.
    total_steps : int
        Agent steps taken in training.
    """

    config: TrainConfig
    learning_curve: np.ndarray
    round_totals: np.ndarray
    round_lengths: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    voltages: np.ndarray
    q: np.ndarray
    keys: np.ndarray
    greedy: Rollout
    total_steps: int
    extras: dict = field(default_factory=dict)

    def policy(self) -> GreedyPolicy:
        """The greedy policy of the final Q-table (with the run's tie rule and ``q_init``)."""
        c = self.config
        if c.ties == "first":
            return GreedyPolicy(self.q, self.keys, c.keying, c.x_min, c.voltages)
        return GreedyPolicy(self.q, self.keys, c.keying, c.x_min, c.voltages, ties=c.ties,
                            tie_key=tie_key(c.seed), counter=c.max_steps, q_init=c.q_init)

    def sample_rounds(self, sample: int) -> slice:
        """Rows of the per-round arrays that belong to 1-based ``sample``."""
        r = self.config.rounds
        return slice((sample - 1) * r, sample * r)


class GreedyPolicy:
    """The greedy policy of a Q-table: ``V = voltages[argmax Q[key(x, v)]]``.

    An unseen state has an all-zero row and so gets action 0 (ties go to the lowest index),
    exactly as during training. With ``ties`` ``last`` or ``random`` (an implementation
    variant) ties go as in training (:func:`pick_action`; an unseen state's row is all
    ``q_init``), the random draw of step ``k`` using the counter ``counter + k``.
    """

    def __init__(self, q: np.ndarray, keys: np.ndarray, keying: Keying, x_min: float,
                 voltages: tuple[float, ...], *, ties: str = "first", tie_key: int = 0,
                 counter: int = 0, q_init: float = 0.0) -> None:
        self.q = q
        self.keying = keying
        self.x_min = x_min
        self.voltages = voltages
        self.index = {(int(k1), int(k2)): i for i, (k1, k2) in enumerate(keys)}
        self.ties = ("first", "last", "random").index(ties)
        self.tie_key = tie_key
        self.counter = counter
        self.q_init = q_init

    def action(self, x: float, v: float, k: int = 0) -> int:
        """Greedy action index at state ``(x, v)`` (``k``: step index, for random ties)."""
        row = self.index.get(self.keying.key(x, v, self.x_min))
        if self.ties == 0:
            return 0 if row is None else int(np.argmax(self.q[row]))
        values = [self.q_init] * len(self.voltages) if row is None else self.q[row].tolist()
        return pick_action(values, self.ties, self.tie_key, self.counter + k)

    def __call__(self, x: float, v: float, k: int = 0) -> float:
        """Voltage (V) of the greedy action at ``(x, v)`` at step ``k`` of a rollout."""
        return self.voltages[self.action(x, v, k)]


class _Table:
    """The reference's Q-table: rows in first-visit order, found by key in a ``dict``."""

    def __init__(self, n_actions: int, q0: float) -> None:
        self.index: dict[tuple[int, int], int] = {}
        self.rows: list[list[float]] = []
        self.keys: list[tuple[int, int]] = []
        self.n_actions = n_actions
        self.q0 = q0

    def row_of(self, key: tuple[int, int]) -> int:
        """Row of ``key``, giving it a new row (all ``q0``) if it is unseen."""
        row = self.index.get(key)
        if row is None:
            row = len(self.rows)
            self.index[key] = row
            self.rows.append([self.q0] * self.n_actions)
            self.keys.append(key)
        return row


def _failure(config: TrainConfig, kind: int, value: float, rnd: int, k: int, xb: float,
             vb: float, V: float, x: float, v: float):
    """The error of a failed check at step ``k`` of round ``rnd`` (0-based, over samples)."""
    where = training_where(config.seed, rnd, config.rounds, k)
    return transition_error(kind, where, value, xb, vb, V, x, v, reward=config.reward,
                            state=config.state, potential=config.potential)


def _shaped(config: TrainConfig, phi, ps: float, rt: float, x: float, v: float, out: bool,
            failed: tuple) -> tuple[float, float]:
    """The shaped reward the update learns from, and ``Phi(s')``: ``(r', pn)``.

    ``Phi(s') = 0`` off the track (:func:`cartpos.rewards.potential.shaped_reward`); raises
    the check's error (``failed``: the :func:`_failure` arguments after ``kind, value``) if
    a potential or the shaped reward is not finite.
    """
    p = config.cart
    pn = 0.0 if out else phi(x, v, p.target, p.dt)
    if not (math.isfinite(ps) and math.isfinite(pn)):
        raise _failure(config, POTENTIAL, pn if math.isfinite(ps) else ps, *failed)
    rq = shaped_reward(rt, config.gamma, ps, pn)
    if not math.isfinite(rq):
        raise _failure(config, SHAPED, rq, *failed)
    return rq, pn


def train_reference(
    config: TrainConfig, progress: Callable[[int], None] | None = None
) -> TrainResult:
    """Train one agent with the paper's protocol, in plain Python.

    Parameters
    ----------
    config : TrainConfig
        The run.
    progress : callable, optional
        Called with the number of samples completed after each sample.

    Returns
    -------
    TrainResult
        Learning curve, every round's trajectory, the Q-table and the greedy rollout.
    """
    p = config.cart
    trk = track_of(p, config.integrator)
    dt, r, x_min = p.dt, p.target, p.x_min
    keying = config.keying
    kcode, use_v, width, vwidth = keying.code, keying.use_velocity, keying.width, keying.vwidth
    trial_call(config.reward, p, config.integrator, config.voltages[0])
    reward = transition_reward(config.reward)
    phi = potential_function(config.potential) if config.potential else None
    volts = config.voltages
    n_a = len(volts)
    lr, gamma = config.lr, config.gamma
    eps, u, acts = exploration_arrays(config)
    n_eps = eps.size
    eps_l, u_l, a_l = eps.tolist(), u.tolist(), acts.tolist()

    n_rounds = config.samples * config.rounds
    steps = config.steps
    positions = np.full((n_rounds, steps + 1), np.nan)
    velocities = np.full((n_rounds, steps + 1), np.nan)
    voltages = np.full((n_rounds, steps), np.nan)
    totals = np.zeros(n_rounds)
    lengths = np.zeros(n_rounds, dtype=np.int32)

    isfinite = math.isfinite
    ties, left, leave_boot, cut_term, clock, before = variant_codes(config)
    tkey = tie_key(config.seed)  # used by the random tie rule only
    bins = kcode != 0
    tab = _Table(n_a, config.q_init)
    table, row_of = tab.rows, tab.row_of

    t = 0
    for rnd in range(n_rounds):
        x, v = p.x0, p.v0
        s = row_of(state_key(kcode, use_v, x, v, x_min, width, vwidth))
        positions[rnd, 0], velocities[rnd, 0] = x, v
        total = 0.0
        ps = 0.0 if phi is None else phi(x, v, r, dt)
        k = 0
        while k < steps:
            j = t if clock == 0 else rnd * steps + k  # the draws' index (see eps_clock)
            if j < n_eps and u_l[j] <= eps_l[j]:
                a = a_l[j]
            else:
                a = (row_argmax(table[s], 0, n_a) if ties == 0 else
                     pick_action(table[s], ties, tkey, t))
            V = volts[a]
            xb, vb = x, v
            x, v, out = transition(trk, x, v, V)
            if not (isfinite(x) and isfinite(v)):
                raise _failure(config, STATE, 0.0, rnd, k + 1, xb, vb, V, x, v)
            if out and before:  # bounds checked before the reward: no reward, no update
                t += 1
                k += 1
                positions[rnd, k], velocities[rnd, k], voltages[rnd, k - 1] = x, v, V
                break
            try:
                if left:  # the reward of the state left (reward_of = "left")
                    rt = float(reward(xb, vb, V, xb, vb, r, dt))
                else:
                    rt = float(reward(xb, vb, V, x, v, r, dt))
            except RewardError as exc:
                where = training_where(config.seed, rnd, config.rounds, k + 1)
                raise RewardError(f"{exc} ({where})") from None
            if not isfinite(rt):
                raise _failure(config, REWARD, rt, rnd, k + 1, xb, vb, V, x, v)
            total += rt
            if not isfinite(total):
                raise _failure(config, TOTAL, total, rnd, k + 1, xb, vb, V, x, v)
            rq = rt
            if phi is not None:  # learn from the shaped reward
                rq, ps = _shaped(config, phi, ps, rt, x, v, out, (rnd, k + 1, xb, vb, V, x, v))
            q_s = table[s]
            if out and not leave_boot:
                new = q_s[a] + lr * (rq - q_s[a])
                s2 = -1
            else:
                key = state_key(kcode, use_v, x, v, x_min, width, vwidth)
                if bins and not key_in_range(key):  # exact keys are always in range
                    raise _failure(config, KEY, 0.0, rnd, k + 1, xb, vb, V, x, v)
                s2 = row_of(key)
                if cut_term and not out and k + 1 == steps:
                    new = q_s[a] + lr * (rq - q_s[a])
                else:
                    new = q_s[a] + lr * (rq + gamma * max(table[s2]) - q_s[a])
            if not isfinite(new):
                raise _failure(config, QVALUE, new, rnd, k + 1, xb, vb, V, x, v)
            q_s[a] = new
            t += 1
            k += 1
            positions[rnd, k], velocities[rnd, k], voltages[rnd, k - 1] = x, v, V
            if out:
                break
            s = s2
        totals[rnd] = total
        lengths[rnd] = k
        if progress is not None and (rnd + 1) % config.rounds == 0:
            progress((rnd + 1) // config.rounds)

    q = np.array(table, dtype=np.float64).reshape(len(table), n_a)
    key_arr = np.array(tab.keys, dtype=np.int64).reshape(len(tab.keys), 2)
    result = TrainResult(
        config=config,
        learning_curve=totals.reshape(config.samples, config.rounds).mean(axis=1),
        round_totals=totals,
        round_lengths=lengths,
        positions=positions,
        velocities=velocities,
        voltages=voltages,
        q=q,
        keys=key_arr,
        greedy=None,  # type: ignore[arg-type]
        total_steps=t,
    )
    result.greedy = rollout(result.policy(), p, config.integrator, steps,
                            reward=rollout_reward(config), label=greedy_label(config.seed))
    return result


def rollout_reward(config: TrainConfig):
    """The reward a rollout of ``config``'s agent scores: its spec, or a variant's wrapper.

    With ``reward_of = "left"`` the reward is scored on the state left; with ``bounds_check =
    "before"`` a step that leaves the bounds scores 0 (training gives it no reward).
    """
    return variant_reward(config.reward, config.reward_of, config.bounds_check,
                          config.x_min, config.x_max)


def variant_reward(reward: str, reward_of: str = "reached", bounds_check: str = "after",
                   x_min: float = -10.0, x_max: float = 20.0):
    """:func:`rollout_reward` from its parts (the track ``[x_min, x_max]`` in m).

    ``reward`` itself for the paper's text, else the wrapper scoring it as ``reward_of`` and
    ``bounds_check`` say. What a variant's references (its optimum, the random policy) are
    scored with, so that they are on the same scale as its runs.
    """
    if reward_of == "reached" and bounds_check == "after":
        return reward
    f = transition_reward(reward)
    left = reward_of == "left"
    before = bounds_check == "before"

    def score(x, v, V, x_next, v_next, r, dt):
        if before and off_track(x_next, x_min, x_max):
            return 0.0
        if left:
            return f(x, v, V, x, v, r, dt)
        return f(x, v, V, x_next, v_next, r, dt)

    score.__qualname__ = reward
    return score

"""The best total reward of a cart task: :func:`best_total_reward`, for any reward spec.

Methods, in the order tried, and what each proves
-------------------------------------------------
Built-in rewards (R1 ``quadratic``, R2 ``tent``, R3 ``sparse``, scored on the position after
each step):

1. ``paper-code`` with ``alpha = -1``: dynamic programming over the finite graph of simulator
   states (:mod:`cartpos.control.optimal.lattice`). Proven.
2. Otherwise the branch and bound of :mod:`cartpos.control.optimal.search`, started from the default
   LQR rounded to the voltage set. Proven when it finishes within ``node_limit`` nodes.
   If it does not, the best sequence found is returned with ``proven = False`` and the
   bound of a relaxation solved by a solver (HiGHS for R2/R3, bounded least squares with real
   voltages for R1), which is valid up to the solver's tolerance; a better sequence from the
   MILP is kept if its re-simulation scores more.

Any other reward spec (a function of the whole transition):

1. The state-graph dynamic programming, as above. Proven.
2. Every sequence, when ``len(voltages) ** steps <= EXHAUSTIVE_LEAVES``. Proven.
3. Otherwise a beam search: ``proven = False`` and ``bound = None`` (nothing bounds an
   arbitrary reward).

The reported value is always the re-scored total of the returned sequence
(:func:`cartpos.control.optimal.verify.score_sequence`).
"""

from __future__ import annotations

import numpy as np

from cartpos.control.optimal import general as _general
from cartpos.control.optimal import lattice as _lattice
from cartpos.control.optimal import milp as _milp
from cartpos.control.optimal.continuous import quadratic_bound
from cartpos.control.optimal.linear import check_problem, response
from cartpos.control.optimal.result import OptimumResult
from cartpos.control.optimal.search import best_sequence
from cartpos.control.optimal.verify import score_sequence
from cartpos.core.dynamics import CartParams
from cartpos.rewards import REWARDS, canonical_reward, transition_reward

BEST_NODE_LIMIT = 20_000_000
"""Default node budget of the branch and bound (about 15 s); the paper's settings need a few
thousand."""


def _incumbent(params: CartParams, integrator: str, volts, steps: int) -> list[float]:
    """A good first sequence for the search: the default LQR rounded to the voltage set."""
    from cartpos.control.controllers import lqr_default
    from cartpos.learn.trajectory import rollout

    try:
        ctrl = lqr_default(params, integrator, levels=tuple(volts))
    except (ValueError, np.linalg.LinAlgError):
        return [float(volts[len(volts) // 2])] * steps
    seq = rollout(ctrl, params, integrator, steps).voltages.tolist()
    return seq + [seq[-1]] * (steps - len(seq))


def _relaxation_bound(params, integrator, reward, volts, steps, time_limit):
    """``(bound, voltages)`` of a solver relaxation (not a proof); either may be ``None``."""
    resp = response(params, integrator, steps)
    if reward == "quadratic":
        bound, _ = quadratic_bound(resp, volts, params)
        return bound, None
    if reward == "tent":
        sol = _milp.tent_program(resp, volts, params, False).solve(time_limit=time_limit)
    else:
        sol = _milp.sparse_program(resp, volts, params, _milp.EDGE, False).solve(
            time_limit=time_limit)
    return sol.bound, sol.voltages


def _builtin(params, integrator, reward, volts, steps, node_limit, time_limit):
    start = _incumbent(params, integrator, volts, steps)
    seq, _, nodes, complete = best_sequence(params, integrator, reward, volts, steps,
                                            incumbent=start, node_limit=node_limit)
    seq = start if seq is None else seq
    value = score_sequence(seq, params, integrator, reward)
    if complete:
        return OptimumResult(value, tuple(seq), True, value, "branch-and-bound")
    bound, alt = _relaxation_bound(params, integrator, reward, volts, steps, time_limit)
    method = "branch-and-bound"
    if alt is not None:
        alt_value = score_sequence(alt, params, integrator, reward)
        if alt_value > value:
            seq, value, method = alt, alt_value, "branch-and-bound+milp"
    bound = None if bound is None else max(float(bound), value)
    note = (f"the branch and bound stopped after {nodes} nodes; the bound is a solver's "
            "relaxation (valid to its tolerance), not a proof")
    return OptimumResult(value, tuple(seq), False, bound, method, note)


def best_total_reward(
    params: CartParams,
    integrator: str,
    reward="sparse",
    *,
    voltages=None,
    steps: int = 50,
    node_limit: int = BEST_NODE_LIMIT,
    time_limit: float = 30.0,
) -> OptimumResult:
    """Best total reward over ``steps`` steps with the allowed voltages, and its proof.

    Parameters
    ----------
    params : CartParams
        The cart and task (start ``(x0, v0)``, target ``r``, track, ``dt``).
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    reward : str or callable
        Any reward spec accepted by :func:`cartpos.rewards.transition_reward` (a built-in
        name or alias, a registered name, ``module:function``, ``expr:...``), or a function
        ``score(x, v, V, x_next, v_next, r, dt)``.
    voltages : sequence of float, optional
        Allowed voltages (V; default ``voltage_grid()``, -5..5 V); validated as ``train``
        validates them.
    steps : int
        Horizon (the episode ends earlier, with that step's reward, if the cart leaves the
        track).
    node_limit : int
        Node budget of the branch and bound (built-in rewards).
    time_limit : float
        Seconds for the fallback relaxation, when the branch and bound does not finish.

    Returns
    -------
    OptimumResult
        ``value`` (the re-scored total of ``voltages``), ``voltages`` (one per step; after
        the episode's end they repeat its last voltage), ``proven``, ``bound`` (a valid
        upper bound, equal to ``value`` when proven; ``None`` when none is known) and
        ``method``. See the module docstring.

    Examples
    --------
    >>> from cartpos.core.dynamics import CartParams
    >>> res = best_total_reward(CartParams(), "paper-code", "R3")
    >>> res.value, res.proven, res.voltages[:3]
    (250.0, True, (5.0, 0.0, 0.0))
    """
    from cartpos.learn.train_config import voltage_grid

    volts, steps = check_problem(params, integrator,
                                 voltage_grid() if voltages is None else voltages, steps)
    if isinstance(reward, str):  # as rollout reads it: a spec, or a transition reward
        spec = canonical_reward(reward)
        name, score = f"reward {reward!r}", transition_reward(spec)
    else:
        spec, name, score = None, "the reward", reward
    if _lattice.applies(params, integrator):
        graph = _lattice.StateGraph(params, integrator, volts)
        if graph.finite:
            _, seq = graph.best(score, steps, name)
            value = score_sequence(seq, params, integrator, score)
            return OptimumResult(value, tuple(seq), True, value, "state-graph-dp")
    if spec in REWARDS:
        return _builtin(params, integrator, spec, volts, steps, node_limit, time_limit)
    if len(volts) ** steps <= _general.EXHAUSTIVE_LEAVES:
        _, seq = _general.beam(params, integrator, score, volts, steps, None, name)
        value = score_sequence(seq, params, integrator, score)
        return OptimumResult(value, tuple(seq), True, value, "exhaustive")
    _, seq = _general.beam(params, integrator, score, volts, steps, name=name)
    value = score_sequence(seq, params, integrator, score)
    return OptimumResult(value, tuple(seq), False, None, "beam-search",
                         "no bound is known for this reward; the value is only achieved")

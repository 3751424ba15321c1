"""Runs the compiled engine cannot take, trained by the reference into the same outputs.

A user reward that numba cannot compile is trained by
:func:`cartpos.agents.qlearning.train_reference`; :func:`reference_outputs` lays its results out
as the kernels do (:class:`~cartpos.engine.pack.Outputs`), with the greedy policy rolled on
every eval cart by :func:`cartpos.rollout.rollout`, so :func:`cartpos.engine.train_batch` gives
one :class:`~cartpos.engine.batch.BatchResult` whatever mix of rewards it is given.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cartpos.agents.qlearning import rollout_reward, train_reference
from cartpos.config import TrainConfig
from cartpos.engine.pack import Outputs
from cartpos.errors import NonFiniteError, RewardError
from cartpos.finite import greedy_label
from cartpos.rollout import rollout


def reference_outputs(configs: Sequence[TrainConfig], kept: tuple[int, ...],
                      carts: np.ndarray | None, return_q: bool):
    """Train ``configs`` with the reference, in order, into fresh :class:`Outputs`.

    Returns
    -------
    Outputs
        The runs' arrays.
    list
        ``(q, keys)`` per run if ``return_q`` (else ``None`` entries).
    tuple or None
        ``(j, error)`` of the first run ``j`` that failed a check (training stops there).
    """
    c0 = configs[0]
    n_eval = 0 if carts is None else carts.shape[0]
    out = Outputs.empty(len(configs), c0.samples, c0.rounds, c0.steps, len(kept), n_eval)
    tables: list = [None] * len(configs)
    for j, c in enumerate(configs):
        try:
            res = train_reference(c)
            runs = []
            for e in range(n_eval):
                a, b = (float(w) for w in carts[e])
                runs.append(rollout(res.policy(), c.cart.replace(alpha=a, beta=b),
                                    c.integrator, c.steps, reward=rollout_reward(c),
                                    label=greedy_label(c.seed, (a, b))))
        except (RewardError, NonFiniteError) as exc:
            return out, tables, (j, exc)
        out.totals[j] = res.round_totals
        out.lengths[j] = res.round_lengths
        for m, s in enumerate(kept):
            rows = res.sample_rounds(s)
            out.kpos[j, m] = res.positions[rows]
            out.kvel[j, m] = res.velocities[rows]
            out.kvlt[j, m] = res.voltages[rows]
        g = res.greedy
        _put_rollout(g, out.gpos[j], out.gvel[j], out.gvlt[j], out.grew[j])
        out.gterm[j] = g.terminated
        for e, ro in enumerate(runs):
            _put_rollout(ro, out.epos[j, e], out.evel[j, e], out.evlt[j, e], out.erew[j, e])
            out.eterm[j, e] = ro.terminated
        out.tsteps[j] = res.total_steps
        out.nstates[j] = res.q.shape[0]
        if return_q:
            tables[j] = (res.q, res.keys)
    return out, tables, None


def _put_rollout(ro, pos: np.ndarray, vel: np.ndarray, vlt: np.ndarray,
                 rew: np.ndarray) -> None:
    n = ro.voltages.size
    pos[:n + 1] = ro.positions
    vel[:n + 1] = ro.velocities
    vlt[:n] = ro.voltages
    rew[:n] = ro.rewards

"""The best achievable on the paper's task: minimum times and best total rewards, with proofs.

For one cart, integrator, voltage set and horizon (the paper's: integers -5..5 V, 50 steps,
start at rest at 0, track [-10, 20]) this package computes

* **minimum time** (:func:`min_time`): for a band (0.1 m, 1 m), the smallest step ``k`` from
  which some allowed voltage sequence keeps ``|x_j - r| <= band`` through the horizon, never
  leaving the track (:mod:`cartpos.control.optimal.bands`);
* **rest** (:func:`rest_time`): the smallest ``k`` with ``x_k = r`` and ``v_k = 0`` exactly in
  the model, held by ``V = 0`` (:mod:`cartpos.control.optimal.rest`);
* **best total reward** (:func:`best_total_reward`) of any reward spec, the episode ending
  (with that step's reward) when the cart leaves the track (:mod:`cartpos.control.optimal.best`);
* the same with **continuous voltages** in ``[min V, max V]`` (:func:`continuous_optimum`:
  solver results, never proven), and the classical baselines (:func:`baseline_rollouts`).

Every result is an :class:`OptimumResult` whose ``proven`` is ``True`` only when its method
proves it: an exhaustive search in the simulator's own arithmetic with valid bounds, an exact
rational search, a finite dynamic program or a theorem; otherwise ``proven`` is ``False`` and
``bound`` holds the best bound known. Every returned sequence is re-simulated and re-scored
(:mod:`cartpos.control.optimal.verify`). :func:`exhaustive_reference` recomputes the small cases
independently in exact rational (or 60-digit) arithmetic; the tests compare the two.
"""

from cartpos.control.optimal.bands import min_time
from cartpos.control.optimal.baselines import BASELINES, baseline_controllers, baseline_rollouts
from cartpos.control.optimal.best import best_total_reward
from cartpos.control.optimal.continuous import BANDS, continuous_optimum
from cartpos.control.optimal.exhaustive import exhaustive_reference
from cartpos.control.optimal.rest import rest_time
from cartpos.control.optimal.result import OptimumResult
from cartpos.control.optimal.summary import PAPER_DT, optimum_summary
from cartpos.control.optimal.verify import score_sequence

__all__ = [
    "BANDS", "BASELINES", "PAPER_DT", "OptimumResult", "baseline_controllers",
    "baseline_rollouts", "best_total_reward", "continuous_optimum", "exhaustive_reference",
    "min_time", "optimum_summary", "rest_time", "score_sequence",
]

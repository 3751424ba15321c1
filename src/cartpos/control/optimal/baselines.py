"""The classical baselines (the paper's P controllers, PD, LQR) with their default tuning."""

from __future__ import annotations

from cartpos.core.dynamics import CartParams
from cartpos.learn.trajectory import rollout

BASELINES: tuple[str, ...] = ("p_kp0.2", "p_kp0.1", "pd", "lqr")
"""Names of :func:`baseline_rollouts`, in order."""


def baseline_controllers(params: CartParams, integrator: str, levels=None) -> dict:
    """The classical baselines with their documented default tuning.

    ``p_kp0.2`` and ``p_kp0.1`` are the paper's P controllers (unsaturated unless ``levels``
    is given, then rounded to it); ``pd`` and ``lqr`` saturate at 5 V
    (:func:`cartpos.control.controllers.pd_default`,
    :func:`cartpos.control.controllers.lqr_default`).
    """
    from cartpos.control.controllers import PController, lqr_default, pd_default

    lv = None if levels is None else tuple(float(v) for v in levels)
    return {
        "p_kp0.2": PController(0.2, params.target, levels=lv),
        "p_kp0.1": PController(0.1, params.target, levels=lv),
        "pd": pd_default(params, integrator, levels=lv),
        "lqr": lqr_default(params, integrator, levels=lv),
    }


def baseline_rollouts(
    params: CartParams,
    integrator: str,
    steps: int = 50,
    *,
    reward: str | None = None,
    levels=None,
) -> dict:
    """Roll every baseline controller: ``{name: Rollout}`` (names in :data:`BASELINES`).

    Parameters
    ----------
    params : CartParams
        The cart and task.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS`.
    steps : int
        Horizon (50).
    reward : str, optional
        Score each step with this reward (zeros if omitted).
    levels : sequence of float, optional
        Round every controller's voltage to this set (for example ``voltage_grid()``), so
        that it plays the agents' action set.

    Returns
    -------
    dict of str to Rollout
        Deterministic; the episode ends when the cart leaves the bounds.
    """
    ctrls = baseline_controllers(params, integrator, levels)
    return {name: rollout(c, params, integrator, steps, reward=reward)
            for name, c in ctrls.items()}

"""Reference policies of a cell's task, scored on the task criteria: what every arm stands beside.

For one task (cart, integrator, voltage set, horizon) and the study's band and hold,
:func:`task_references` rolls, once (memoised), with :func:`cartpos.learn.trajectory.rollout`:

``uniform random policy``
    :func:`cartpos.study.optimum.random_rollouts`: the very episodes of the normalization's
    low reference; each task criterion is its mean over the episodes (a share for a 0/1
    criterion), a time that may not happen its share and median
    (:func:`cartpos.analysis.criteria.censored_summary`).
``constant +V V``
    Open loop: the same voltage at every step, for every voltage of the action set.
``P-controller (Kp = 0.2 V/m)``
    The paper's proportional controller, rounded to the action set
    (:func:`cartpos.control.optimal.baseline_controllers`).
``LQR``
    :func:`cartpos.control.controllers.lqr_default`, saturated at 5 V and rounded to the action set.
``fastest into the band``
    The voltage sequence of :func:`cartpos.control.optimal.min_time` for the band (the earliest step
    from which the cart can stay in ``r ± band`` to the horizon), played open loop; ``proven``
    says whether that step is proven the earliest.

Every deterministic reference keeps the voltages it played, so :func:`reference_totals`
scores it under any arm's reward (as the arm's runs are scored:
:func:`cartpos.learn.qlearning.rollout_reward`).
"""

from __future__ import annotations

import functools

import numpy as np

from cartpos.analysis.criteria import CRITERIA, TASK_CRITERIA, Task, censored_summary, task_metrics
from cartpos.errors import CartposError
from cartpos.learn.train_config import TrainConfig
from cartpos.study.optimum import RANDOM_EPISODES, RANDOM_SEED, random_rollouts

RANDOM = "uniform random policy"
"""Name of the random-policy reference."""

P_GAIN = "p_kp0.2"
"""The paper's P-controller among :data:`cartpos.control.optimal.BASELINES`."""

OPTIMUM = "fastest into the band"
"""Name of the :func:`cartpos.control.optimal.min_time` reference."""


def constant_name(volts: float) -> str:
    """``"constant +5 V"``: the open-loop reference that applies ``volts`` at every step."""
    return f"constant {volts:+g} V"


def _fixed(seq):
    seq = [float(v) for v in seq]
    return lambda x, v, k: seq[k]


def _entry(name: str, kind: str, ro, task: Task, **extra) -> dict:
    return {"name": name, "kind": kind, "metrics": task_metrics(ro, task),
            "voltages": [float(v) for v in ro.voltages], **extra}


@functools.lru_cache(maxsize=64)
def _references(params, integrator: str, voltages: tuple[float, ...], steps: int,
                band: float, hold: int) -> tuple[dict, ...]:
    from cartpos.control.optimal import baseline_controllers, min_time
    from cartpos.learn.trajectory import rollout

    task = Task(params.target, band, hold, steps, params.x_min, params.x_max)
    out = []
    eps = random_rollouts(params, integrator, voltages, steps)
    per = [task_metrics(ro, task) for ro in eps]
    mean = {}
    for name in TASK_CRITERIA:
        c = CRITERIA[name]
        vals = np.array([np.nan if m[c.metric] is None else m[c.metric] for m in per])
        mean[c.metric] = (censored_summary(vals) if c.undefined == "censored"
                          else float(np.mean(vals)))
    out.append({"name": RANDOM, "kind": "random", "metrics": mean, "voltages": None,
                "episodes": RANDOM_EPISODES, "seed": RANDOM_SEED})
    for v in voltages:
        ro = rollout(_fixed([v] * steps), params, integrator, steps, label="a reference")
        out.append(_entry(constant_name(v), "open loop", ro, task, volts=float(v)))
    ctrls = baseline_controllers(params, integrator, levels=voltages)
    for key, name in ((P_GAIN, "P-controller (Kp = 0.2 V/m)"), ("lqr", "LQR")):
        ro = rollout(ctrls[key], params, integrator, steps, label="a reference")
        out.append(_entry(name, "controller", ro, task))
    try:
        res = min_time(params, integrator, band, voltages, steps)
    except CartposError as exc:
        res, note = None, str(exc)
    else:
        note = res.note
    if res is not None and res.voltages is not None:
        ro = rollout(_fixed(res.voltages), params, integrator, steps, label="a reference")
        out.append(_entry(OPTIMUM, "optimum", ro, task, proven=bool(res.proven),
                          step=res.value, note=note))
    else:
        out.append({"name": OPTIMUM, "kind": "optimum", "metrics": None, "voltages": None,
                    "proven": bool(res.proven) if res is not None else False, "note": note})
    return tuple(out)


def task_key(config: TrainConfig) -> tuple:
    """What a cell's references depend on: cart, integrator, voltage set, horizon."""
    return (config.cart, config.integrator, tuple(config.voltages), int(config.steps))


def task_references(config: TrainConfig, band: float, hold: int) -> list[dict]:
    """The reference policies of ``config``'s task (see the module docstring), memoised.

    Returns
    -------
    list of dict
        One per reference: ``name``, ``kind`` (``"random"``, ``"open loop"``,
        ``"controller"``, ``"optimum"``), ``metrics`` (task metric key -> value, the random
        policy's means and censored summaries; ``None`` for an optimum that was not found),
        ``voltages`` (the sequence played; ``None`` for the random policy), and for the
        optimum ``proven``, ``step`` and ``note``.
    """
    return [dict(r) for r in _references(*task_key(config), float(band), int(hold))]


def reference_totals(config: TrainConfig, refs: list[dict]) -> dict[str, float]:
    """Each deterministic reference's total under ``config``'s reward, scored as its runs.

    The random policy's is :func:`cartpos.study.optimum.random_total`; a reference without
    voltages is left out.
    """
    from cartpos.control.optimal import score_sequence
    from cartpos.learn.qlearning import rollout_reward

    score = rollout_reward(config)
    return {r["name"]: score_sequence(r["voltages"], config.cart, config.integrator, score)
            for r in refs if r["voltages"] is not None}


__all__ = ["OPTIMUM", "RANDOM", "constant_name", "reference_totals", "task_key",
           "task_references"]

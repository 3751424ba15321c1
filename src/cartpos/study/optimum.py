"""The optimum of a cell's task, for the report's optimality gap: ONE adapter to the optimum.

:func:`best_total` is the only place the study asks :mod:`cartpos.control.optimal` for a
best total reward. It asks for the best total reward over the cell's horizon for the cell's
cart, integrator, voltage set and reward
(:func:`cartpos.control.optimal.best_total_reward`, which takes any reward spec), scored as
the cell's runs are scored: a variant's ``reward_of`` and
``bounds_check`` (:func:`cartpos.learn.qlearning.rollout_reward`) apply to its optimum and to
its random-policy reference alike, so a variant arm on the optimal path scores 1. It returns
``{"value", "proven", "bound", "note"}``: ``proven`` is True only when the optimizer proves
``value`` optimal; otherwise ``bound`` is a proven upper bound (or ``None``) and the report
says "not proven". A task the optimizer refuses gives ``value = None`` with the reason in
``note``.

:func:`random_total` is the other end of the report's normalized scores: the expected total of
the uniform random policy on the cell (a fixed seed, with an interval), and :func:`normalizer`
pairs the two: ``(score - low) / (optimum - low)`` is 0 for the random policy and 1 at the
optimum (Agarwal et al. 2021 normalize Atari scores between random and human the same way).
"""

from __future__ import annotations

import functools

from cartpos.errors import CartposError
from cartpos.learn.train_config import TrainConfig


def _key(config: TrainConfig) -> tuple:
    return (config.cart, config.integrator, config.reward, config.reward_of,
            config.bounds_check, tuple(config.voltages), config.steps)


def _scorer(params, reward: str, reward_of: str, bounds_check: str):
    """The reward a cell's runs are scored with (a variant's wrapper, or the spec itself)."""
    from cartpos.learn.qlearning import variant_reward

    return variant_reward(reward, reward_of, bounds_check, params.x_min, params.x_max)


@functools.lru_cache(maxsize=256)
def _solve(params, integrator: str, reward: str, reward_of: str, bounds_check: str,
           voltages: tuple[float, ...], steps: int) -> dict:
    from cartpos.control import optimal

    try:
        res = optimal.best_total_reward(params, integrator,
                                        _scorer(params, reward, reward_of, bounds_check),
                                        voltages=voltages, steps=steps)
    except CartposError as exc:
        return {"value": None, "proven": False, "bound": None, "note": str(exc)}
    if res.value is None:
        return {"value": None, "proven": False, "bound": res.bound, "note": res.note or res.method}
    return {"value": float(res.value), "proven": bool(res.proven),
            "bound": None if res.bound is None else float(res.bound),
            "note": res.method if res.note is None else f"{res.method}: {res.note}"}


def best_total(config: TrainConfig) -> dict:
    """Best total reward of ``config``'s task (see the module docstring); memoised per task."""
    return dict(_solve(*_key(config)))


RANDOM_EPISODES = 1000
"""Episodes of the uniform random policy per cell for the normalization's low reference."""

RANDOM_SEED = 0
"""Seed of those episodes (the same for every cell: same cell, same reference, bit for bit)."""


def random_rollouts(params, integrator: str, voltages, steps: int, reward=None,
                    episodes: int = RANDOM_EPISODES, seed: int = RANDOM_SEED) -> list:
    """The uniform random policy's episodes on a task: the one place they are drawn.

    ``episodes`` rollouts (:func:`cartpos.learn.trajectory.rollout`) from the cart's start, each
    step's voltage drawn uniformly from ``voltages`` (from ``SeedSequence(seed)``), ending
    like training does when the cart leaves the track; scored with ``reward`` (a spec or a
    transition reward; zeros if omitted). The same draws for every reward, so the random
    policy's trajectories (and task criteria) are one set per task.
    """
    import numpy as np

    from cartpos.learn.trajectory import rollout

    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    volts = np.asarray(voltages, dtype=float)
    picks = rng.integers(0, volts.size, size=(int(episodes), int(steps)))
    out = []
    for i in range(int(episodes)):
        row = volts[picks[i]]
        out.append(rollout(lambda x, v, k, row=row: row[k], params, integrator, steps,
                           reward=reward, label="the random-policy reference"))
    return out


@functools.lru_cache(maxsize=256)
def _random(params, integrator: str, reward: str, reward_of: str, bounds_check: str,
            voltages: tuple[float, ...], steps: int, episodes: int, seed: int) -> dict:
    import numpy as np

    from cartpos.analysis.stats import percentile_bootstrap

    try:
        eps = random_rollouts(params, integrator, voltages, steps,
                              _scorer(params, reward, reward_of, bounds_check), episodes, seed)
    except CartposError as exc:
        return {"value": None, "low": None, "high": None, "n": 0, "note": str(exc)}
    totals = np.array([float(np.sum(ro.rewards)) for ro in eps])
    e = percentile_bootstrap(totals, "mean", seed=seed)
    return {**e.to_dict(), "episodes": int(episodes), "seed": int(seed),
            "note": f"mean total of {int(episodes)} episodes of the uniform random policy "
                    f"(seed {int(seed)}; {e.method} of the mean)"}


def random_total(config: TrainConfig, episodes: int = RANDOM_EPISODES,
                 seed: int = RANDOM_SEED) -> dict:
    """Expected total reward of the uniform random policy on ``config``'s task, with interval.

    ``episodes`` rollouts from the cell's start, each step's voltage drawn uniformly from the
    cell's voltage set (from ``SeedSequence(seed)``), ending like training does when the cart
    leaves the track. Returns ``{"value", "low", "high", "n", "method", "episodes", "seed",
    "note"}`` (the mean total and a 95% percentile-bootstrap interval of it); memoised per task.
    """
    return dict(_random(*_key(config), int(episodes), int(seed)))


def normalizer(config: TrainConfig) -> dict:
    """The normalization of a cell: ``(score - low) / (optimum - low)``.

    ``optimum`` is :func:`best_total` (``proven`` says whether it is proven, else it is the
    optimizer's best found, with its bound); ``low`` is :func:`random_total`. ``usable`` is
    False (with ``why``) when the optimum is unknown or not above the random policy's mean;
    such a cell is left out of normalized aggregates.
    """
    opt, low = best_total(config), random_total(config)
    out = {"optimum": opt, "low": low, "usable": False, "why": ""}
    if opt.get("value") is None:
        out["why"] = f"optimum unknown ({opt.get('note', '')})"
    elif low.get("value") is None:
        out["why"] = f"random-policy reference unknown ({low.get('note', '')})"
    elif not opt["value"] > low["value"]:
        out["why"] = "optimum not above the random policy's mean"
    else:
        out["usable"] = True
    return out


def normalize(values, norm: dict):
    """``(values - low) / (optimum - low)`` for a usable :func:`normalizer`, else NaNs.

    :func:`cartpos.analysis.criteria.normalized_score` with the cell's ends.
    """
    from cartpos.analysis.criteria import normalized_score

    if not norm["usable"]:
        return normalized_score(values, None, None)
    return normalized_score(values, norm["low"]["value"], norm["optimum"]["value"])

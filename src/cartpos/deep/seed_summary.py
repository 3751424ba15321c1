"""Deep runs over seeds: one row per run, and their summary with bootstrap intervals.

The runs themselves are trained by the study runner (:mod:`cartpos.study.deep_runs`).
"""

from __future__ import annotations

import numpy as np

from cartpos.analysis import criteria
from cartpos.analysis.stats import N_BOOT_PERCENTILE
from cartpos.deep.agent import DeepResult

MIN_SEEDS = 10
"""Seeds a deep result of the report is given over, at least."""


RESULT_KEYS: tuple[str, ...] = (
    "algo", "integrator", "observation", "reward", "seed", "timesteps", "trained_steps",
    "n_envs", "elapsed_s", "total_reward", "settle_step", "steady_start", "steady_width",
    "distance_to_target", "terminated", "final_distance", "tail_width", "final_return")
"""The keys of :func:`result_row`, in order."""


def result_row(res: DeepResult) -> dict:
    """One JSON-ready row of a finished run: its setup and its greedy rollout's metrics."""
    config, m = res.config, res.metrics
    return {
        "algo": config.algo, "integrator": config.integrator,
        "observation": config.observation, "reward": config.reward, "seed": config.seed,
        "timesteps": config.total_timesteps, "trained_steps": res.trained_steps,
        "n_envs": config.n_envs,
        "elapsed_s": res.elapsed_s,
        "total_reward": m["total_reward"], "settle_step": m["settle_step"],
        "steady_start": m["steady_start"], "steady_width": m["steady_width"],
        "distance_to_target": m["distance_to_target"], "terminated": m["terminated"],
        "final_distance": criteria.final_distance(res.greedy.positions, config.target),
        "tail_width": float(np.ptp(res.greedy.positions[-10:])),
        "final_return": float(np.mean(res.learning_curve[-10:]))
        if res.learning_curve.size else None,
    }


def summarize_study(rows: list[dict], n_boot: int = N_BOOT_PERCENTILE,
                    seed: int = 0) -> list[dict]:
    """Aggregate study rows over seeds: one row per (algo, integrator, observation).

    Keys: ``algo, integrator, observation, timesteps`` (budget), ``trained_steps`` (the most
    of any seed), ``seeds``; ``settled_share`` (fraction of
    seeds whose greedy rollout ends, and stays, within +-1 m of r) with its 95 %
    Clopper-Pearson interval ``settled_share_ci_low/high``
    (:func:`cartpos.analysis.stats.binomial_share`); ``total_reward_median`` with
    ``total_reward_ci_low/high``; ``final_distance_median`` (m) with
    ``final_distance_ci_low/high``; ``elapsed_s_median`` (s).
    """
    from cartpos.analysis.stats import binomial_share, summarize

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["algo"], r["integrator"], r["observation"]), []).append(r)
    out = []
    for (algo, integ, obs), rs in groups.items():
        tot = summarize([r["total_reward"] for r in rs], n_boot=n_boot, seed=seed)
        dist = summarize([r["final_distance"] for r in rs], n_boot=n_boot, seed=seed)
        settled = [float(r["settle_step"] is not None) for r in rs]
        share = binomial_share(settled)
        lo, hi = share.low, share.high
        out.append({
            "algo": algo, "integrator": integ, "observation": obs,
            "timesteps": rs[0]["timesteps"],
            "trained_steps": max(r.get("trained_steps", r["timesteps"]) for r in rs),
            "seeds": len(rs),
            "settled_share": float(np.mean(settled)), "settled_share_ci_low": lo,
            "settled_share_ci_high": hi,
            "total_reward_median": tot["median"], "total_reward_ci_low": tot["ci_low"],
            "total_reward_ci_high": tot["ci_high"],
            "final_distance_median": dist["median"], "final_distance_ci_low": dist["ci_low"],
            "final_distance_ci_high": dist["ci_high"],
            "elapsed_s_median": float(np.median([r["elapsed_s"] for r in rs])),
        })
    return out


def interval(median: float, low: float, high: float, digits: int = 4) -> str:
    """``"m [lo, hi]"`` with ``digits`` significant digits."""
    return f"{median:.{digits}g} [{low:.{digits}g}, {high:.{digits}g}]"


def study_markdown(summary: list[dict]) -> str:
    """:func:`summarize_study` output as a GitHub markdown table."""
    lines = ["| agent | integrator | observation | budget (steps) | seeds | settles within "
             "±1 m [95 % CI] | total reward, median [95 % CI] | "
             f"{criteria.label('final_distance')}, median [95 % CI] | train time (s) |",
             "|" + "---|" * 9]
    for r in summary:
        share, tot, dist = (
            interval(scale * r[center], scale * r[f"{key}_ci_low"], scale * r[f"{key}_ci_high"],
                     digits)
            for center, key, scale, digits in (
                ("settled_share", "settled_share", 100.0, 3),
                ("total_reward_median", "total_reward", 1.0, 4),
                ("final_distance_median", "final_distance", 1.0, 2)))
        lines.append(
            f"| {r['algo'].upper()} | {r['integrator']} | {r['observation']} | "
            f"{r['timesteps']} | {r['seeds']} | {share} % | {tot} | {dist} | "
            f"{r['elapsed_s_median']:.0f} |")
    return "\n".join(lines)

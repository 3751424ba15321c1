"""The study report's expected stage costs grow with its size (arms, seeds, strata)."""

import pytest

from cartpos.report.study_report import family_resamples, render_costs
from cartpos.study.spec import study_from_dict


def spec(arms: int, seeds: int, strata: int = 1):
    data = {"name": "sized", "seeds": f"0:{seeds}", "base": {"samples": 2},
            "arm": [{"name": f"a{i}", "reward": "quadratic", "gamma": 0.9 - 0.01 * i}
                    for i in range(arms)]}
    if strata > 1:
        data["strata"] = ["integrator"]
        data["grid"] = {"integrator": ["paper-code", "euler", "exact"][:strata]}
    return study_from_dict(data, "sized.toml")


def total(*args) -> float:
    return sum(render_costs(spec(*args)).values())


def test_more_arms_seeds_or_strata_cost_more():
    assert total(3, 20) < total(6, 20) < total(9, 20)
    assert total(3, 20) < total(3, 200)
    assert total(9, 200, 1) < total(9, 200, 2)
    parts = render_costs(spec(9, 200, 2))
    assert set(parts) == {"statistics", "figures", "writing"}
    assert parts["statistics"] > parts["figures"] > parts["writing"] > 0


def test_pair_resamples_grow_with_the_square_of_the_pairs():
    # m pairs at Holm's levels: between tail m (m + 1) / alpha and 2 tail m^2 / alpha
    for arms in (4, 9, 12):
        m = arms * (arms - 1) / 2
        assert 25 * m * (m + 1) / 0.05 <= family_resamples(arms) <= 2 * 25 * m * m / 0.05
    assert family_resamples(2) == pytest.approx(1000)  # one pair: at least N_BOOT
    assert family_resamples(1) == 0


def test_the_statistics_cost_grows_with_the_runs_it_resamples():
    """Every pair's resample redraws both arms' runs: 5x the seeds is about 4x the cost."""
    from cartpos.study.spec import load_study

    small, large = (render_costs(load_study("paper", seeds=range(n)))["statistics"]
                    for n in (200, 1000))
    assert 3.0 < large / small < 5.0


def test_planned_families_and_ticks_reach_the_whole_stage():
    from cartpos.report import study_report as sr

    st = spec(3, 20, strata=2)
    per_stratum = len(sr.VERDICT_CRITERIA) + len(sr.TASK_VERDICT)
    across = len(sr.AGGREGATE_TASK) + len(sr.VERDICT_CRITERIA)
    assert sr.planned_families(st) == [3] * (2 * per_stratum + across)
    assert sr.planned_families(st, with_strata=True)[-1] == (3, 2)
    seen = []
    ticks = sr._Ticks(st, lambda f, what: seen.append((f, what)))
    for arms in sr.planned_families(st):
        ticks(arms, "x")
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)

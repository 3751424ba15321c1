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

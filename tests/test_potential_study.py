"""The shipped potential-shaping study: a tiny run, and shaped arms scored on the base reward."""

from __future__ import annotations

import contextlib
import json
import math

import pytest

from cartpos.cli.main import main
from cartpos.infra.io import dumps
from cartpos.study.results import load_cells
from cartpos.study.spec import load_study, read_toml, resolve_path, study_from_dict
from cartpos.study.store import open_reader

pytestmark = pytest.mark.slow  # a study run and its report


def _tiny_toml(tmp_path) -> str:
    """The shipped study with 2 seeds and a tiny protocol, written as TOML."""
    data = read_toml(resolve_path("potential-shaping"))
    assert len(data["arm"]) == 9
    data["seeds"] = "0:2"
    data["base"].update({"samples": 2, "rounds": 3, "steps": 12, "n_train": 60})
    study_from_dict(data)  # checks
    lines = [f"name = {json.dumps(data['name'])}", f"seeds = {json.dumps(data['seeds'])}",
             'strata = ["integrator"]', "[base]"]
    lines += [f"{k} = {dumps(v)}" for k, v in data["base"].items()]
    lines += ["[grid]", f"integrator = {dumps(data['grid']['integrator'])}"]
    for arm in data["arm"]:
        lines += ["[[arm]]"] + [f"{k} = {json.dumps(v)}" for k, v in arm.items()]
    lines += ["[measure]", "eval_carts = [[-1.01, 10.0]]"]
    path = tmp_path / "shaping.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.fixture(scope="module")
def shaping_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("shaping")
    f = _tiny_toml(d)
    with contextlib.chdir(d):
        assert main(["study", "run", f, "--no-progress"]) == 0
        assert main(["study", "report", f]) == 0
    return d


def test_shaped_arms_have_the_base_rewards_optimum_and_gap(shaping_run):
    res = json.loads((shaping_run / "results" / "potential-shaping-report" /
                      "report.json").read_text())
    assert res["runs"]["done"] == 36 and len(res["per_stratum"]) == 2
    for stratum in res["per_stratum"]:
        arms = {a["arm"]: a for a in stratum["arms"]}
        assert len(arms) == 9
        for base in ("R1", "R2", "R3"):
            for label in (f"{base} + Phi = -|x - r|", f"{base} + Phi = -(x - r)^2/10"):
                # a shaped arm is scored on its base reward: same optimum, same random low
                for key in ("optimum", "random_policy", "reward", "normalized"):
                    assert arms[label][key] == arms[base][key], (label, key)
            assert arms[base]["optimum"]["value"] is not None


def test_shaped_rows_record_the_base_reward_and_the_potential(shaping_run):
    study = load_study(shaping_run / "shaping.toml")
    store = open_reader(shaping_run / "results" / "potential-shaping.sqlite")
    try:
        cells = load_cells(study, store)
    finally:
        store.close()
    shaped = plain = 0
    for runs in cells.values():
        cfg = runs.cell.config
        for m in runs.metrics:
            if cfg.potential:
                shaped += 1
                assert m["potential_start"] == -10.0  # both potentials: Phi(x0 = 0) = -10
                if m["terminated"]:
                    assert m["potential_end"] == 0.0
                assert math.isfinite(m["shaped_total_reward"])
            else:
                plain += 1
                assert "shaped_total_reward" not in m and "potential_start" not in m
            if cfg.reward == "sparse":  # the base reward: a sum of R3's 0, 1 and 5
                assert m["total_reward"] == round(m["total_reward"])
    assert shaped == 24 and plain == 12  # 6 shaped and 3 plain arms, 2 integrators, 2 seeds

import contextlib
import json
import sys

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from cartpos.cli.main import main
from cartpos.config import TrainConfig
from cartpos.study import compare
from cartpos.study.optimum import best_total

STUDY = """
name = "rep"
seeds = "0:8"
chunk_size = 5
strata = ["integrator"]
[base]
samples = 4
[grid]
integrator = ["paper-code", "euler"]
[[arm]]
name = "R1"
reward = "quadratic"
[[arm]]
name = "R3"
reward = "sparse"
[[arm]]
name = "R3 fast"
reward = "sparse"
lr = 0.5
[measure]
eval_carts = [[-1.01, 10.0]]
"""


def test_probability_of_improvement_known_answers():
    # x = 3 beats 1; x = 5 beats 1 and 4 and ties 5: (1 + 2 + 0.5) / 6
    p = compare.probability_of_improvement([[3, 5]], [[1, 4, 5]])
    assert p["value"] == pytest.approx(3.5 / 6)
    q = compare.probability_of_improvement([[3, 5]], [[1, 4, 5]], lower_is_better=True)
    assert q["value"] == pytest.approx(2.5 / 6)
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 20, 200).astype(float), rng.integers(0, 20, 150).astype(float)
    u = stats.mannwhitneyu(x, y).statistic / (x.size * y.size)
    r = compare.probability_of_improvement([x], [y], seed=5)
    assert r["value"] == pytest.approx(u) and r["low"] < u < r["high"]
    # strata are averaged: a sure win in one, a sure loss in the other
    s = compare.probability_of_improvement([[1, 1], [0, 0]], [[0, 0], [1, 1]])
    assert s["value"] == pytest.approx(0.5)
    inf = compare.probability_of_improvement([[1, np.inf]], [[2, 2]], lower_is_better=True)
    assert inf["value"] == pytest.approx(0.5)


def test_interval_is_scipys_stratified_bootstrap():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=40), rng.normal(3, 1, size=30)
    got = compare.interval([a, b], "iqm", seed=11, n_boot=500)
    assert got["value"] == pytest.approx(stats.trim_mean(np.concatenate([a, b]), 0.25))
    ref = stats.bootstrap(
        (a, b), lambda *xs, axis=-1: stats.trim_mean(np.concatenate(xs, axis=axis), 0.25,
                                                     axis=axis),
        n_resamples=500, paired=False, vectorized=True, method="percentile", batch=250,
        rng=np.random.default_rng(np.random.SeedSequence(11)))
    assert (got["low"], got["high"]) == tuple(map(float, ref.confidence_interval))
    assert compare.interval([a, b], "iqm", seed=11, n_boot=500) == got
    assert compare.interval([[np.nan]])["value"] is None
    assert compare.interval([[2.0, 2.0, 2.0]]) == {"value": 2.0, "low": 2.0, "high": 2.0, "n": 3}
    assert compare.interval([[1.0, 2.0], [5.0]])["low"] is None  # a stratum of one run


def test_profile_known_answer():
    taus = np.array([0.0, 1.0, 2.0])
    got = compare.profile([[0.0, 2.0, np.nan], [1.0]], taus)
    np.testing.assert_allclose(got, [(1 / 3 + 0) / 2, (1 / 3 + 1) / 2, (2 / 3 + 1) / 2])


def test_optimum_adapter_is_honest():
    assert best_total(TrainConfig(reward="sparse", integrator="paper-code")) == \
        {"value": 250.0, "proven": True, "bound": 250.0, "note": "state-graph-dp"}
    user = best_total(TrainConfig(reward="somemod:fn"))
    assert user["value"] is None and not user["proven"]


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("rep")
    f = d / "rep.toml"
    f.write_text(STUDY)
    with contextlib.chdir(d):
        assert main(["study", "run", str(f), "--no-progress"]) == 0
        assert main(["study", "report", str(f)]) == 0
        assert main(["study", "export", str(f), "--format", "csv"]) == 0
    return d


def test_report_files_and_numbers(study_dir):
    out = study_dir / "results" / "rep-report"
    for name in ("report.md", "report.html", "report.json", "figures/learning_curves.png",
                 "figures/profiles.png", "figures/intervals.png"):
        assert (out / name).exists(), name
    res = json.loads((out / "report.json").read_text())
    assert res["runs"] == {"done": 48, "total": 48}
    assert [a["label"] for a in res["arms"]] == ["R1", "R3", "R3 fast"]
    frame = pd.read_csv(study_dir / "results" / "rep.csv")
    for a in res["arms"]:
        rows = frame[frame["arm"] == a["label"]]
        share = a["metrics"]["has_steady"]["mean"]["value"]
        # strata weigh equally; here both strata hold 8 runs, so it is the plain share
        assert share == pytest.approx(rows["steady_start"].notna().mean())
        med = a["metrics"]["final_reward"]["median"]
        assert med["value"] == pytest.approx(rows["final_reward"].median())
        assert med["low"] <= med["value"] <= med["high"]
        assert [c["stratum"] for c in a["cells"]] == ["paper-code", "euler"]
    poi = res["probability_of_improvement"]
    m = poi["steady_time"]["matrix"]
    for i in range(3):
        for j in range(3):
            if i != j:
                assert m[i][j]["value"] + m[j][i]["value"] == pytest.approx(1.0)
    # greedy reward compared only between arms with the same reward
    tr = poi["total_reward"]["matrix"]
    assert tr[0][1] is None and tr[1][2] is not None
    gaps = [c["optimum"] for c in res["arms"][1]["cells"]]
    assert gaps[0] == {"value": 250.0, "proven": True, "bound": 250.0, "note": "state-graph-dp"}
    md = (out / "report.md").read_text()
    assert "## Probability of improvement" in md and "(proven)" in md
    html = (out / "report.html").read_text()
    assert html.count('src="data:image/png;base64,') == 3


def test_status_json_and_text(study_dir, monkeypatch, capsys):
    monkeypatch.chdir(study_dir)
    assert main(["study", "status", "rep.toml", "--seeds", "0:10", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert (rec["done"], rec["missing"], rec["total"]) == (48, 12, 60)
    assert [a["missing"] for a in rec["arms"]] == [4, 4, 4]


def test_export_csv_and_parquet_have_the_same_columns(study_dir, monkeypatch, capsys):
    pytest.importorskip("pyarrow")
    monkeypatch.chdir(study_dir)
    assert main(["study", "export", "rep.toml", "--format", "parquet",
                 "--out", "x/runs.parquet"]) == 0
    csv = pd.read_csv(study_dir / "results" / "rep.csv")
    pq = pd.read_parquet(study_dir / "x" / "runs.parquet")
    assert list(csv.columns) == list(pq.columns)
    assert len(csv) == len(pq) == 48
    assert list(csv.columns[:5]) == ["study", "arm", "stratum", "config_id", "seed"]
    np.testing.assert_array_equal(csv["final_reward"].to_numpy(), pq["final_reward"].to_numpy())
    assert sorted(set(zip(csv["arm"], csv["seed"], csv["stratum"], strict=True))) == sorted(
        (a, s, st) for a in ("R1", "R3", "R3 fast") for s in range(8)
        for st in ("paper-code", "euler"))


def test_parquet_without_pyarrow_names_the_extra(study_dir, monkeypatch, capsys):
    monkeypatch.chdir(study_dir)
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    assert main(["study", "export", "rep.toml", "--format", "parquet", "--out", "y.parquet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'cartpos[parquet]'" in err
    assert not (study_dir / "y.parquet").exists()


def test_report_of_an_empty_store(tmp_path, monkeypatch, capsys):
    f = tmp_path / "rep.toml"
    f.write_text(STUDY)
    monkeypatch.chdir(tmp_path)
    assert main(["study", "report", str(f), "--out", "r"]) == 0
    res = json.loads((tmp_path / "r" / "report.json").read_text())
    assert res["runs"] == {"done": 0, "total": 48}
    assert "**Incomplete**: 48 runs are missing" in (tmp_path / "r" / "report.md").read_text()
    assert not (tmp_path / "results").exists()  # a report never creates a store

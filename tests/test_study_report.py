import contextlib
import json
import sys

import numpy as np
import pandas as pd
import pytest

from cartpos.cli.main import main
from cartpos.learn.train_config import TrainConfig
from cartpos.report import study_report as report_mod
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
[[arm]]
name = "R1 + effort"
reward_expr = "-(x_next - r)**2 - 0.5*V**2"
[measure]
eval_carts = [[-1.01, 10.0]]
"""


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


ARMS = ["R1", "R3", "R3 fast", "R1 + effort"]


def test_report_files_and_numbers(study_dir):
    out = study_dir / "results" / "rep-report"
    for name in ("report.md", "report.html", "report.json", "figures/profiles.png"):
        assert (out / name).exists(), name
    res = json.loads((out / "report.json").read_text())
    assert res["runs"] == {"done": 64, "total": 64}
    assert [s["stratum"] for s in res["per_stratum"]] == ["paper-code",
                                                           "euler"]
    frame = pd.read_csv(study_dir / "results" / "rep.csv")
    for s in res["per_stratum"]:
        assert [a["arm"] for a in s["arms"]] == ARMS
        for a in s["arms"]:
            rows = frame[(frame["arm"] == a["arm"]) & (frame["stratum"] == s["stratum"])]
            share = a["metrics"]["has_steady"]["mean"]["value"]
            assert share == pytest.approx(rows["steady_start"].notna().mean())
            med = a["metrics"]["final_reward"]["median"]
            assert med["value"] == pytest.approx(rows["final_reward"].median())
            assert med["low"] <= med["value"] <= med["high"]
        pairs = s["verdict"]["total_reward_normalized"]["pairs"]
        assert len(pairs) == 6 and all(p["p"]["value"] >= 0.5 for p in pairs)
        assert list(s["scorecard"]["arms"]) != [] and set(s["scorecard"]["arms"]) == set(ARMS)
        for a, card in s["scorecard"]["arms"].items():  # every run has the task criteria
            rows = frame[(frame["arm"] == a) & (frame["stratum"] == s["stratum"])]
            assert card["success"]["value"] == pytest.approx(rows["task_success"].mean())
            assert card["leave_step"]["happened"] == int(rows["task_leaves"].sum())
    r3 = res["per_stratum"][0]["arms"][1]
    assert r3["optimum"] == {"value": 250.0, "proven": True, "bound": 250.0,
                             "note": "state-graph-dp"}
    assert r3["random_policy"]["episodes"] == 1000 and r3["normalized"]
    assert "total_reward_normalized" in res["aggregate_normalized"]["arms"]["R1"]
    md = (out / "report.md").read_text()
    assert (md.index("## Scorecard: the task") < md.index("## How well each arm optimizes its "
                                                          "own reward")
            < md.index("## Stratum: paper-code"))
    assert "(proven)" in md and "no detectable difference" in md
    html = (out / "report.html").read_text()
    assert html.count('src="data:image/png;base64,') == len(list((out / "figures").glob("*")))


def test_html_keeps_reward_expressions_intact(study_dir):
    from html.parser import HTMLParser

    class Collect(HTMLParser):
        def __init__(self):
            super().__init__()
            self.stack, self.code, self.strong = [], [], 0

        def handle_starttag(self, tag, attrs):
            self.stack.append(tag)
            self.strong += tag == "strong"
            if tag == "code":
                self.code.append("")

        def handle_endtag(self, tag):
            self.stack.pop()

        def handle_data(self, data):
            if self.stack and self.stack[-1] == "code":
                self.code[-1] += data

    p = Collect()
    p.feed((study_dir / "results" / "rep-report" / "report.html").read_text())
    expr = TrainConfig(reward="expr:-(x_next - r)**2 - 0.5*V**2").reward[5:]
    assert "**" in expr
    assert expr in p.code and p.strong == 0


def _cells(values: dict):
    """A two-stratum study of two arms with the given total rewards (no training)."""
    from cartpos.study.results import CellRuns
    from cartpos.study.spec import study_from_dict

    study = study_from_dict({"name": "syn", "seeds": "0:6", "strata": ["integrator"],
                             "grid": {"integrator": ["paper-code", "euler"]},
                             "arm": [{"name": "A", "reward": "quadratic"},
                                     {"name": "B", "reward": "quadratic", "lr": 0.1}]},
                            "syn.toml")
    cells = {}
    for c in study.cells:
        tot = values[(c.arm, c.config.integrator)]
        ms = [{"total_reward": t, "final_reward": t, "steady_start": 1.0, "steady_time_s": 0.2,
               "steady_width": 0.0, "mean_distance": 0.0} for t in tot]
        cells[c.config_id] = CellRuns(c, np.arange(len(tot)), ms)
    return study, cells


REFS = {"paper-code": (-100.0, 0.0), "euler": (-2000.0, -200.0)}
"""(low, optimum) per integrator for the synthetic normalization."""


def _fake_normalizer(config):
    lo, hi = REFS[config.integrator]
    return {"optimum": {"value": hi, "proven": True, "bound": hi, "note": "test"},
            "low": {"value": lo, "low": lo, "high": lo, "n": 1, "method": "test"},
            "usable": True, "why": ""}


def test_per_stratum_first_normalized_aggregate_and_no_pooled_raw(monkeypatch):
    monkeypatch.setattr(report_mod, "normalizer", _fake_normalizer)
    rng = np.random.default_rng(4)
    values = {("A", "paper-code"): np.zeros(6), ("B", "paper-code"): np.zeros(6),
              ("A", "euler"): np.round(rng.uniform(-1900, -300, 6), 1),
              ("B", "euler"): np.round(rng.uniform(-1900, -300, 6), 1)}
    study, cells = _cells(values)
    res = report_mod.analyse(study, cells)
    for s, integ in zip(res["per_stratum"], ("paper-code", "euler"), strict=True):
        for a in s["arms"]:
            got = a["metrics"]["total_reward"]["median"]["value"]
            assert got == float(np.median(values[(a["arm"], integ)]))
    for arm in ("A", "B"):
        per = [(values[(arm, g)] - lo) / (hi - lo) for g, (lo, hi) in REFS.items()]
        norm = np.concatenate(per)
        agg = res["aggregate_normalized"]["arms"][arm]["total_reward_normalized"]
        # rliable's aggregate median: the median of the per-stratum means, not of the runs
        assert agg["median"]["value"] == pytest.approx(float(np.median([p.mean() for p in
                                                                         per])))
        srt = np.sort(norm)
        assert agg["iqm"]["value"] == pytest.approx(float(np.mean(srt[3:9])))
        pooled = float(np.median(np.concatenate([values[(arm, g)] for g in REFS])))
        text = json.dumps(res)
        assert repr(pooled) not in text and str(pooled) not in text


def test_verdict_no_difference_and_a_clear_winner():
    rng = np.random.default_rng(9)
    x = rng.normal(size=40)
    same = report_mod.compare_arms({"A": [x], "B": [rng.permutation(x)]}, "steady_time", 3)
    (p,) = same["pairs"]
    assert not p["detectable"] and p["p"]["value"] == 0.5
    line = "\n".join(report_mod.verdict_lines(same, "under euler"))
    assert "no detectable difference" in line
    apart = report_mod.compare_arms({"A": [x], "B": [x + 6.0]}, "total_reward_normalized", 3)
    (p,) = apart["pairs"]
    assert p["detectable"] and p["better"] == "B" and p["p"]["value"] == 1.0
    assert p["p"]["low"] >= 0.95 and p["iqm_difference"]["value"] == pytest.approx(6.0)
    line = "\n".join(report_mod.verdict_lines(apart, "under euler"))
    assert "B scores a higher normalized greedy return than A under euler: P(better) = 1.00" \
        in line
    assert [r["arm"] for r in apart["ranking"]] == ["B", "A"]
    drawn = report_mod.compare_arms({"A": [x], "B": [rng.normal(size=40)]}, "steady_time", 3)
    assert not drawn["pairs"][0]["detectable"]
    assert drawn["pairs"][0]["seeds_for_power"] > 40


def test_status_json_and_text(study_dir, monkeypatch, capsys):
    monkeypatch.chdir(study_dir)
    assert main(["study", "status", "rep.toml", "--seeds", "0:10", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert (rec["done"], rec["missing"], rec["total"]) == (64, 16, 80)
    assert [a["missing"] for a in rec["arms"]] == [4, 4, 4, 4]


def test_export_csv_and_parquet_have_the_same_columns(study_dir, monkeypatch, capsys):
    pytest.importorskip("pyarrow")
    monkeypatch.chdir(study_dir)
    assert main(["study", "export", "rep.toml", "--format", "parquet",
                 "--out", "x/runs.parquet"]) == 0
    csv = pd.read_csv(study_dir / "results" / "rep.csv")
    pq = pd.read_parquet(study_dir / "x" / "runs.parquet")
    assert list(csv.columns) == list(pq.columns)
    assert len(csv) == len(pq) == 64
    assert list(csv.columns[:5]) == ["study", "arm", "stratum", "config_id", "seed"]
    np.testing.assert_array_equal(csv["final_reward"].to_numpy(), pq["final_reward"].to_numpy())
    assert sorted(set(zip(csv["arm"], csv["seed"], csv["stratum"], strict=True))) == sorted(
        (a, s, st) for a in ARMS for s in range(8)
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
    # no store at all (a typo in --store, or no run yet): refused, nothing created
    assert main(["study", "report", str(f), "--out", "r"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "store 'results/" in err and "does not exist" in err
    assert not (tmp_path / "results").exists() and not (tmp_path / "r").exists()
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "rep.sqlite").write_bytes(b"")  # a store with no runs yet
    assert main(["study", "report", str(f), "--out", "r"]) == 0
    res = json.loads((tmp_path / "r" / "report.json").read_text())
    assert res["runs"] == {"done": 0, "total": 64}
    assert "**Incomplete**: 64 runs are missing" in (tmp_path / "r" / "report.md").read_text()
    assert (tmp_path / "results" / "rep.sqlite").read_bytes() == b""  # a report never writes


def test_normalizer_references_and_unknown_optimum():
    from cartpos.study.optimum import normalize, normalizer, random_total

    cfg = TrainConfig(reward="sparse", integrator="paper-code")
    low = random_total(cfg, episodes=200, seed=3)
    assert low == random_total(cfg, episodes=200, seed=3)  # fixed seed, same reference
    assert low["low"] <= low["value"] <= low["high"] and low["episodes"] == 200
    n = normalizer(cfg)
    assert n["usable"] and n["optimum"]["value"] == 250.0 and n["optimum"]["proven"]
    lo = n["low"]["value"]
    np.testing.assert_allclose(normalize([lo, 250.0], n), [0.0, 1.0])
    user = normalizer(TrainConfig(reward="somemod:fn"))
    assert not user["usable"] and user["why"].startswith("optimum unknown")
    assert np.isnan(normalize([1.0], user)).all()


def test_a_cell_without_an_optimum_is_left_out_and_named(monkeypatch):
    def fake(config):
        out = _fake_normalizer(config)
        if config.integrator == "euler" and config.lr == 0.1:
            out = {**out, "usable": False, "why": "optimum unknown (test)"}
        return out

    monkeypatch.setattr(report_mod, "normalizer", fake)
    vals = {(a, g): np.arange(6.0) - 50.0 for a in ("A", "B") for g in REFS}
    study, cells = _cells(vals)
    res = report_mod.analyse(study, cells)
    agg = res["aggregate_normalized"]
    assert agg["left_out"] == ["B under euler: optimum unknown (test)"]
    assert agg["arms"]["B"]["total_reward_normalized"]["median"]["n"] == 6  # paper-code only
    assert agg["arms"]["A"]["total_reward_normalized"]["median"]["n"] == 12
    assert [r["arm"] for r in agg["verdict"]["total_reward_normalized"]["ranking"]] == ["A"]
    md = report_mod.markdown(res, {}, "store")
    assert "Left out of these aggregates: B under euler: optimum unknown (test)." in md


def test_ranked_by_iqm_means_by_the_iqm_not_the_median():
    x = np.array([0.0, 0.0, 4.0, 4.0, 5.0, 9.0, 9.0, 9.0])  # median 4.5, IQM 5.5
    y = np.array([0.0, 0.0, 4.8, 4.8, 4.8, 4.8, 9.0, 9.0])  # median 4.8, IQM 4.8
    v = report_mod.compare_arms({"Y": [y], "X": [x]}, "total_reward_normalized", 0)
    assert [r["arm"] for r in v["ranking"]] == ["X", "Y"]
    assert [r["iqm"]["value"] for r in v["ranking"]] == [5.5, pytest.approx(4.8)]
    line = report_mod.verdict_lines(v, "")[0]
    assert line.index("X 5.5") < line.index("Y 4.8")


def test_exact_needs_every_run_and_missing_values_are_counted_in_words():
    v = report_mod.compare_arms({"A": [np.array([1.0, 1.0, np.nan])],
                                 "B": [np.array([1.0, 1.0, 1.0])]}, "steady_width", 0)
    ranks = {r["arm"]: r for r in v["ranking"]}
    assert not ranks["A"]["exact"] and ranks["B"]["exact"]
    assert (ranks["A"]["defined"], ranks["A"]["runs"]) == (2, 3)
    assert not v["pairs"][0]["exact"]
    text = " ".join(report_mod.verdict_lines(v, ""))
    assert "2 of 3 runs have a value" in text and "exactly tied" not in text


def test_across_strata_power_uses_the_stratified_variance():
    from cartpos.analysis import stats

    rng = np.random.default_rng(12)
    tied = np.ones(200)
    xa, xb = rng.normal(0.1, 1.0, 200), rng.normal(0.0, 1.0, 200)
    v = report_mod.compare_arms({"A": [tied, xa], "B": [tied, xb]},
                                "total_reward_normalized", 0)
    p = v["pairs"][0]
    assert not p["detectable"]
    test = stats.rank_test([tied, xa], [tied, xb])
    assert p["seeds_for_power"] == test.seeds_for_power(alpha=0.05, power=0.8)
    # a stratum where every run ties adds no variance: about a quarter of the one-sample
    # formula's seeds (the 1810 said where about 453 were needed)
    one = stats.seeds_for_power(p["p"]["value"], alpha=0.05, power=0.8)
    assert p["seeds_for_power"] == pytest.approx(one / 4, rel=0.02)


def test_the_report_names_the_bootstrap_core_that_draws_its_intervals(study_dir):
    """The intervals come from stats.resample_distribution; the report says so, with its count."""
    from cartpos.analysis import stats

    out = study_dir / "results" / "rep-report"
    md = (out / "report.md").read_text()
    assert (f"bootstrap intervals ({stats.N_BOOT} resamples drawn by "
            "`cartpos.analysis.stats.resample_distribution`, bit for bit those of "
            "`scipy.stats.bootstrap`;") in md
    methods = json.loads((out / "report.json").read_text())["methods"]
    assert methods["interval"].startswith(
        "percentile stratified bootstrap (cartpos.analysis.stats.resample_distribution:")

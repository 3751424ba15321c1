"""The task scorecard of a study report: task criteria, references, verdict (known answers)."""

import json

import numpy as np
import pytest

from cartpos.analysis import criteria
from cartpos.analysis.metrics import rollout_metrics
from cartpos.learn.qlearning import rollout_reward
from cartpos.learn.train_config import TrainConfig
from cartpos.learn.trajectory import Rollout, rollout
from cartpos.report import scorecard
from cartpos.report import study_report as report_mod
from cartpos.study.optimum import normalize, normalizer
from cartpos.study.references import RANDOM, constant_name, task_references
from cartpos.study.results import CellRuns
from cartpos.study.spec import StudyError, study_from_dict


def _ro(xs, terminated, dt=0.2):
    xs = np.asarray(xs, float)
    n = xs.size - 1
    return Rollout(xs, np.zeros(n + 1), np.full(n, 2.0), np.zeros(n), terminated, dt)


def test_task_criteria_known_answers():
    # leaves at step 5 (25 > 20): steps 5 and 6 count 20 m (the track's worst distance from 10)
    task = criteria.Task(10.0, band=1.0, hold=2, steps=6, x_min=-10.0, x_max=20.0)
    m = criteria.task_metrics(_ro([0, 5, 9, 10.5, 10, 25], True), task)
    assert m["task_mean_distance"] == pytest.approx((5 + 1 + 0.5 + 0 + 20 + 20) / 6)
    assert m["task_band_share"] == pytest.approx(3 / 6)
    assert (m["task_success"], m["task_leaves"], m["task_leave_step"], m["task_entry_step"]) \
        == (0.0, 1.0, 5.0, 2.0)
    assert m["control_effort"] == pytest.approx(5 * 4.0 * 0.2)
    # stays: inside for the last 3 steps (10.5, 10, 9.5), never leaves
    task = criteria.Task(10.0, band=1.0, hold=3, steps=6)
    m = criteria.task_metrics(_ro([0, 5, 9, 10, 10.5, 10, 9.5], False), task)
    assert (m["task_success"], m["task_leaves"], m["task_leave_step"]) == (1.0, 0.0, None)
    assert m["task_band_share"] == pytest.approx(5 / 6)
    assert m["task_mean_distance"] == pytest.approx(7 / 6)
    # one step more of hold reaches the 9 m step (in the band too), two more the 5 m step
    assert criteria.task_metrics(_ro([0, 5, 9, 10, 10.5, 10, 9.5], False),
                                 criteria.Task(10.0, hold=6, steps=6))["task_success"] == 0.0
    with pytest.raises(criteria.ParameterError, match="hold 7 exceeds the horizon of 6"):
        criteria.Task(10.0, hold=7, steps=6)
    with pytest.raises(criteria.ParameterError, match="band must be a finite number > 0 m"):
        criteria.Task(10.0, band=0.0)


def test_constant_voltage_reference_equals_a_hand_rollout():
    cfg = TrainConfig(reward="quadratic", integrator="euler", dt=0.2)
    x, v, xs = 0.0, 0.0, [0.0]
    for _ in range(cfg.steps):  # forward Euler by hand: x' = x + dt v, v' = v + dt (a v + b V)
        x, v = x + cfg.dt * v, v + cfg.dt * (cfg.alpha * v + cfg.beta * 5.0)
        xs.append(x)
        if not cfg.x_min <= x <= cfg.x_max:
            break
    assert np.allclose(xs, [0, 0, 2, 5.6, 10.48, 16.384, 23.1072])  # leaves after 6 steps
    d = [abs(p - 10.0) for p in xs[1:-1]] + [20.0] * (cfg.steps - 5)
    refs = {r["name"]: r for r in task_references(cfg, 1.0, 10)}
    got = refs[constant_name(5.0)]["metrics"]
    assert got["task_leave_step"] == 6.0 and got["task_entry_step"] == 4.0  # 10.48 m
    assert got["task_mean_distance"] == pytest.approx(np.mean(d)) == pytest.approx(18.58528)
    assert got["task_band_share"] == pytest.approx(1 / 50) and got["task_success"] == 0.0
    assert got["control_effort"] == pytest.approx(6 * 25 * 0.2)
    assert refs["LQR"]["metrics"]["task_success"] == 1.0
    assert refs[RANDOM]["metrics"]["task_leave_step"]["runs"] == 1000


def _fake_cells(spec: dict, plays: dict):
    """A study whose greedy policies are given voltage sequences (no training).

    ``plays[(arm, integrator)]`` is a list of per-seed open-loop sequences; each run's row is
    what measure would store for that greedy rollout.
    """
    study = study_from_dict(spec, "fake.toml")
    cells = {}
    for c in study.cells:
        cfg, ms, seqs = c.config, [], []
        for seq in plays[(c.arm, cfg.integrator)]:
            ro = rollout(lambda x, v, k, s=seq: s[k], cfg.cart, cfg.integrator, cfg.steps,
                         reward=rollout_reward(cfg))
            m = rollout_metrics(ro, cfg.target)
            m.update(criteria.task_metrics(ro, criteria.Task.of(cfg, study.band, study.hold)))
            m["total_reward"] = m["final_reward"] = float(np.sum(ro.rewards))
            m["mean_distance"] = m["distance_to_target"]
            ms.append(m)
            seqs.append(ro.voltages)
        n = len(ms)
        cells[c.config_id] = CellRuns(c, np.arange(n), ms, {
            "learning_curve": [np.array([m["total_reward"]]) for m in ms],
            "greedy_voltages": seqs})
    return study, cells


SPEC = {"name": "fake", "seeds": "0:6", "strata": ["integrator"],
        "grid": {"integrator": ["paper-code"]},
        "arm": [{"name": "A", "reward": "quadratic"}, {"name": "B", "reward": "sparse"}]}


def test_all_leave_gets_one_sentence_no_ranking_and_plus_5v_is_flagged():
    plus5, minus5 = [5.0] * 50, [-5.0] * 50
    study, cells = _fake_cells(SPEC, {("A", "paper-code"): [plus5] * 6,
                                      ("B", "paper-code"): [minus5] * 6})
    res = report_mod.analyse(study, cells)
    sc = res["per_stratum"][0]["scorecard"]
    assert sc["leaving"]["all"] and sc["leaving"]["runs"] == 12
    assert sc["verdict"] == {}  # nothing ranked on the task
    md = report_mod.markdown(res, {}, "store")
    card = md[md.index("## Scorecard"):md.index("## How well")]
    assert ("every greedy rollout of every arm leaves the track (12 of 12, 100%), at a median "
            "step of 2.5") in card
    assert "ranked by" not in card
    flagged = {f["criterion"] for f in sc["flags"]["A"]}
    assert flagged == set(scorecard.RANKED)  # "+5 V always" beats no open-loop policy
    assert "A is no better than an open-loop policy" in card
    assert "than applying +0 V at every step" in card  # 0 V stays 10 m away, never leaves


def test_an_arm_that_controls_the_cart_is_ranked_and_not_flagged():
    opt = [5.0] + [0.0] * 49  # paper-code: 10 m after one step, held by 0 V
    study, cells = _fake_cells(SPEC, {("A", "paper-code"): [opt] * 6,
                                      ("B", "paper-code"): [[5.0] * 50] * 6})
    res = report_mod.analyse(study, cells)
    sc = res["per_stratum"][0]["scorecard"]
    assert not sc["leaving"]["all"] and sc["flags"]["A"] == []
    assert list(sc["arms"]) == ["A", "B"]
    assert sc["arms"]["A"]["success"]["value"] == 1.0
    assert sc["verdict"]["success"]["pairs"][0]["better"] == "A"
    md = report_mod.markdown(res, {}, "store")
    # 6 of 6 and 0 of 6 with their Clopper-Pearson intervals (scipy: [0.541, 1] and [0, 0.459])
    assert ("success (in the band for the last steps), by share, higher is better: best A 100% "
            "[54%, 100%]; detectably behind the best (Holm-corrected): B 0% [0%, 46%].") in md
    assert "every greedy rollout of B leaves the track" in md
    # normalized task scores: A is the best reference (1), and the cross-evaluation diagonal
    # is each arm's own normalized greedy return
    a = res["aggregate_task"]["arms"]["A"]
    assert a["band_share_normalized"]["iqm"]["value"] == 1.0
    assert a["task_distance_normalized"]["iqm"]["value"] == 1.0
    cross = sc["cross"]["cells"]
    own = {r["arm"]: r["metrics"]["total_reward_normalized"]["iqm"]["value"]
           for r in res["per_stratum"][0]["arms"]}
    assert cross["A"]["A"]["iqm"] == pytest.approx(own["A"]) == pytest.approx(1.0)
    assert cross["B"]["B"]["iqm"] == pytest.approx(own["B"])
    cfg_b = study.cells[1].config  # R3 judging A's policy: the optimal path scores 250
    assert cross["A"]["B"]["iqm"] == pytest.approx(float(normalize([250.0],
                                                                   normalizer(cfg_b))[0]))


def test_censored_time_is_never_a_number_equal_to_the_horizon():
    assert criteria.censored_summary([np.nan] * 4) == {"runs": 4, "happened": 0, "share": 0.0,
                                                       "median": None}
    spec = {**SPEC, "grid": {"integrator": ["euler"]}}
    # no steady state: +1 V then random-looking voltages that leave
    rng = np.random.default_rng(0)
    plays = {(a, "euler"): [list(rng.choice([-5.0, 5.0], 50)) for _ in range(6)]
             for a in ("A", "B")}
    study, cells = _fake_cells(spec, plays)
    for r in cells.values():
        assert np.isnan(r.values("steady_time_s")).all()
    horizon = 50 * 0.2
    res = report_mod.analyse(study, cells)
    s = res["per_stratum"][0]
    for card in s["scorecard"]["arms"].values():
        assert card["steady_time"] == {"runs": 6, "happened": 0, "share": 0.0, "median": None}
    for a in s["arms"]:
        e = a["metrics"]["steady_time"]["median"]
        assert e["value"] is None  # not the horizon
    text = json.dumps(s["arms"])
    assert f'"value": {horizon}' not in text and f'"value": {horizon:.1f}' not in text


def test_reward_of_left_on_the_optimal_path_is_normalized_to_one():
    from cartpos.control.optimal import best_total_reward

    for reward in ("sparse", "quadratic"):
        cfg = TrainConfig(reward=reward, integrator="paper-code", dt=0.2, reward_of="left")
        seq = best_total_reward(cfg.cart, cfg.integrator, reward).voltages  # as reached
        ro = rollout(lambda x, v, k, s=seq: s[k], cfg.cart, cfg.integrator, cfg.steps,
                     reward=rollout_reward(cfg))
        total = float(ro.rewards.sum())
        norm = normalizer(cfg)
        assert norm["optimum"]["proven"] and norm["optimum"]["value"] == total
        runs = CellRuns(study_from_dict({"name": "x", "seeds": "0:5", "base": {
            "reward": reward, "integrator": "paper-code", "reward_of": "left"}}).cells[0],
            np.arange(5), [{"total_reward": total, "final_reward": total}] * 5)
        vals = report_mod.cell_values(runs, norm)
        assert vals["total_reward_normalized"].tolist() == [1.0] * 5
        assert vals["at_optimum"].tolist() == [1.0] * 5
    assert normalizer(cfg.replace(reward_of="reached"))["optimum"]["value"] == 0.0


def test_band_and_hold_are_study_settings():
    s = study_from_dict({**SPEC, "measure": {"band": 0.5, "hold": 20}}, "s.toml")
    assert (s.band, s.hold) == (0.5, 20)
    assert (study_from_dict(SPEC, "s.toml").band, study_from_dict(SPEC, "s.toml").hold) \
        == (criteria.DEFAULT_BAND, criteria.DEFAULT_HOLD)
    with pytest.raises(StudyError, match=r"\[measure\]: band must be a number > 0 \(m\), got -1"):
        study_from_dict({**SPEC, "measure": {"band": -1}}, "s.toml")
    with pytest.raises(StudyError, match="hold 60 exceeds steps 50"):
        study_from_dict({**SPEC, "measure": {"hold": 60}}, "s.toml")


def test_store_never_mixes_rows_of_two_measures(tmp_path):
    from cartpos.study.store import ARRAYS, Row, StoreError, encode, open_writer

    study = study_from_dict(SPEC, "s.toml")
    path = tmp_path / "s.sqlite"
    with open_writer(path, study.name) as store:  # an earlier cartpos: rows, no measure entry
        store.write_rows([Row("c", 0, "{}", "{}", tuple(encode(n, np.zeros(0))
                                                        for n in ARRAYS))])
    with open_writer(path, study.name) as store, \
            pytest.raises(StoreError, match="measured by an earlier cartpos"):
        store.check_study(study)
    fresh = tmp_path / "f.sqlite"
    with open_writer(fresh, study.name) as store:
        store.check_study(study)
        assert store.measured() == {"version": 2, "band": 1.0, "hold": 10}
    other = study_from_dict({**SPEC, "measure": {"band": 0.5}}, "s.toml")
    with open_writer(fresh, study.name) as store, \
            pytest.raises(StoreError, match="was written with measure"):
        store.check_study(other)


def test_measure_stores_the_task_criteria_with_the_study_band(tmp_path):
    from cartpos.learn.engine import train_batch
    from cartpos.study.measure import run_metrics

    cfgs = [TrainConfig(reward="sparse", integrator="paper-code", samples=3, seed=s)
            for s in range(2)]
    batch = train_batch(cfgs, keep_samples=(1,))
    for i, cfg in enumerate(cfgs):
        m = run_metrics(batch, i, 0.5, 5)
        want = criteria.task_metrics(batch.greedy_rollout(i), criteria.Task.of(cfg, 0.5, 5))
        assert {k: m[k] for k in want} == want
        assert set(want) == {criteria.get(n).metric for n in criteria.TASK_CRITERIA}


@pytest.mark.slow
def test_readme_example_study_report_says_euler_rollouts_leave(tmp_path, monkeypatch):
    """The README's example study (20 of its seeds): under euler every rollout leaves, the
    reference rows are shown, and under paper-code the arms are ranked on the task."""
    import re
    from pathlib import Path

    from cartpos.cli.main import main

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    toml = re.search(r"cat > readme-rewards.toml <<'TOML'\n(.*?)\nTOML", readme, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "readme-rewards.toml").write_text(toml + "\n")
    assert main(["study", "run", "readme-rewards.toml", "--seeds", "0:20", "--no-progress"]) == 0
    assert main(["study", "report", "readme-rewards.toml", "--seeds", "0:20"]) == 0
    md = (tmp_path / "results" / "readme-rewards-report" / "report.md").read_text()
    card = md[md.index("## Scorecard"):md.index("## How well")]
    euler = card[card.index("### Under euler"):]
    assert "Under euler, every greedy rollout of every arm leaves the track (60 of 60, 100%)" \
        in euler and "by share" not in euler
    for row in ("| uniform random policy", "| constant +5 V |", "| P-controller", "| LQR |",
                "| fastest into the band (proven) |"):
        assert row in euler, row
    paper = card[card.index("### Under paper-code"):card.index("### Under euler")]
    assert "success (in the band for the last steps), by share, higher is better:" in paper

import numpy as np
import pytest

from cartpos.analysis import criteria
from cartpos.analysis.metrics import rollout_metrics
from cartpos.errors import ParameterError
from cartpos.learn.trajectory import Rollout


def _ro(xs, rewards=None, dt=0.2, terminated=False):
    xs = np.asarray(xs, float)
    n = xs.size - 1
    return Rollout(xs, np.zeros(n + 1), np.ones(n), np.asarray(rewards if rewards is not None
                                                                else np.ones(n), float),
                   terminated, dt)


def test_three_distances_are_three_names():
    # a cycle 8, 10, 12 around r = 10 after two steps: min 0, mean 4/3, final |12 - 10|
    ro = _ro([0, 5, 8, 10, 12, 8, 10, 12, 8, 10, 12])
    score = {n: criteria.get(n).score(ro, criteria.Task(10.0)) for n in
             ("cycle_min_distance", "cycle_mean_distance", "final_distance")}
    assert score == {"cycle_min_distance": 0.0, "cycle_mean_distance": pytest.approx(4 / 3),
                     "final_distance": 2.0}
    assert criteria.get("steady_start").score(ro, criteria.Task(10.0)) == 2.0
    assert criteria.get("steady_time").score(ro, criteria.Task(10.0)) == pytest.approx(0.4)
    assert criteria.get("steady_width").score(ro, criteria.Task(10.0)) == 4.0
    assert len({c.label for c in criteria.CRITERIA.values()}) == len(criteria.CRITERIA)


def test_scores_match_the_stored_metrics():
    ro = _ro([0, 6, 9, 10, 10, 10, 10], rewards=[-100, -16, -1, 0, 0, 0])
    m = rollout_metrics(ro, 10.0)
    m["mean_distance"] = float(np.mean(np.abs(np.asarray(m["steady_positions"]) - 10.0)))
    m["final_distance"] = abs(float(ro.positions[-1]) - 10.0)
    task = criteria.Task(10.0, hold=2, steps=6)
    m.update(criteria.task_metrics(ro, task))
    assert m["task_success"] == 1.0  # 9 m lies in the band:
    assert m["task_band_share"] == pytest.approx(5 / 6)
    for c in criteria.CRITERIA.values():
        if c.score is None:
            continue
        got = c.score(ro, task)
        if m[c.metric] is None:
            assert np.isnan(got), c.name
            continue
        assert got == pytest.approx(m[c.metric]), c.name
    assert criteria.get("total_reward").score(ro, criteria.Task(10.0)) == -117.0


def test_undefined_values_and_lookup():
    ro = _ro(np.arange(11.0))  # never repeats
    assert np.isnan(criteria.get("steady_width").score(ro, criteria.Task(10.0)))
    v = np.array([1.0, np.nan])
    np.testing.assert_array_equal(criteria.for_ranking(v, "steady_width"), [1.0, np.inf])
    np.testing.assert_array_equal(criteria.for_ranking(v, "total_reward"), [1.0, -np.inf])
    assert criteria.get("distance_to_target").name == "cycle_min_distance"  # by stored key
    assert criteria.label("steady_width") == "steady-cycle width (m)"
    with pytest.raises(ParameterError, match="unknown criterion 'distance'"):
        criteria.get("distance")
    with pytest.raises(ParameterError, match="'steady_time' is a time that may not happen"):
        criteria.for_ranking(v, "steady_time")


def test_task_criteria_over_runs_known_answers_and_one_by_one():
    # r = 10, band 1, the last 2 of 4 steps; the track -10..20, so the worst distance is 20 m
    task = criteria.Task(10.0, hold=2, steps=4)
    stays = _ro([0, 9.5, 10, 10.5, 10.2])
    leaves = _ro([0, 9, 25], terminated=True)  # off the track at step 2: steps 2..4 at 20 m
    never = _ro([0, 1, 2, 3, 4])
    many = criteria.task_metrics_many([stays, leaves, never], task)
    assert many[1] == {"task_success": 0.0, "task_band_share": 0.25,
                       "task_mean_distance": 15.25, "task_leaves": 1.0, "task_leave_step": 2.0,
                       "task_entry_step": 1.0, "control_effort": pytest.approx(0.4)}
    assert many[0]["task_success"] == 1.0 and many[0]["task_leave_step"] is None
    assert many[0]["task_mean_distance"] == pytest.approx(0.3)
    assert many[2]["task_entry_step"] is None and many[2]["task_band_share"] == 0.0
    # the padded array form gives each run the bits it gets alone
    assert many == [criteria.task_metrics(ro, task) for ro in (stays, leaves, never)]
    h = criteria.horizon(criteria.Trajectories.of([stays, leaves]), task)
    assert h.left.tolist() == [-1, 2] and h.entry.tolist() == [1, 1]


# ---------------------------------------------------------------------- over a cell's runs
def test_has_steady_gap_and_at_optimum_known_answers():
    nan = float("nan")
    steady = criteria.has_steady([0.0, nan, 12.0])
    assert steady.dtype == np.float64 and steady.tolist() == [1.0, 0.0, 1.0]
    gap = criteria.optimality_gap([40.0, 37.5, nan], 40.0)
    assert gap.tolist()[:2] == [0.0, 2.5] and np.isnan(gap[2])
    assert np.isnan(criteria.optimality_gap([1.0, 2.0], None)).all()  # optimum unknown
    at = criteria.at_optimum([0.0, 1e-9, 2e-9, -1.0, nan])
    assert at.tolist()[:4] == [1.0, 1.0, 0.0, 1.0] and np.isnan(at[4])  # the tolerance: 1e-9
    assert criteria.at_optimum([0.5], tol=0.5).tolist() == [1.0]


def test_normalized_score_known_answers():
    v = criteria.normalized_score([-10.0, 0.0, 15.0, 40.0], -10.0, 40.0)
    assert v.tolist() == [0.0, 0.2, 0.5, 1.0]
    # lower is better (a distance): the best reference below low still maps to 1
    assert criteria.normalized_score([20.0, 5.0], 20.0, 5.0).tolist() == [0.0, 1.0]
    assert np.isnan(criteria.normalized_score([1.0, 2.0], None, 3.0)).all()
    assert np.isnan(criteria.normalized_score([1.0], 0.0, None)).all()


def test_the_normalizers_are_the_registrys_arithmetic():
    from cartpos.report.scorecard import normalize_task
    from cartpos.study.optimum import normalize

    x = np.array([-3.0, 0.1, 7.25])
    reward = {"usable": True, "low": {"value": -3.0}, "optimum": {"value": 9.5}}
    assert normalize(x, reward).tobytes() == criteria.normalized_score(x, -3.0, 9.5).tobytes()
    assert np.isnan(normalize(x, {**reward, "usable": False})).all()
    task = {"usable": True, "low": 4.0, "best": 0.5}
    assert normalize_task(x, task).tobytes() == criteria.normalized_score(x, 4.0, 0.5).tobytes()
    assert np.isnan(normalize_task(x, {**task, "usable": False})).all()


def test_derived_entries_are_what_the_study_report_shows():
    from cartpos.report import study_report as R
    from cartpos.study.results import CellRuns

    assert set(criteria.DERIVED) == {"has_steady", "gap", "at_optimum"}
    for name, d in criteria.DERIVED.items():
        m = R.BY_KEY[name]
        assert (m.label, m.unit, m.lower_is_better, m.stat) == (d.label, d.unit,
                                                                d.lower_is_better, d.stat)
    assert R.BY_KEY["band_share_normalized"].label == criteria.normalized_label("band_share")
    nan = float("nan")
    metrics = [{"steady_start": 3, "total_reward": 40.0, "final_reward": 1.0},
               {"steady_start": None, "total_reward": 30.0, "final_reward": 0.5}]
    runs = CellRuns(None, np.arange(2), metrics)
    norm = {"usable": True, "low": {"value": 20.0}, "optimum": {"value": 40.0}}
    v = R.cell_values(runs, norm)
    assert v["has_steady"].tolist() == [1.0, 0.0]
    assert v["gap"].tolist() == [0.0, 10.0] and v["at_optimum"].tolist() == [1.0, 0.0]
    assert v["total_reward_normalized"].tolist() == [1.0, 0.5]
    assert np.isnan(v["steady_time"][1])
    unknown = R.cell_values(runs, {"usable": False, "low": {"value": nan},
                                   "optimum": {"value": None}})
    assert np.isnan(unknown["gap"]).all() and np.isnan(unknown["at_optimum"]).all()


def test_final_distance_is_one_definition():
    from types import SimpleNamespace

    from cartpos.deep.seed_summary import result_row

    nan = float("nan")
    assert criteria.final_distance([0.0, 4.0, 12.5], 10.0) == 2.5
    assert criteria.final_distance([0.0, 9.25, nan, nan], 10.0) == 0.75  # padding skipped
    assert np.isnan(criteria.final_distance([], 10.0))
    ro = Rollout(positions=np.array([0.0, 3.0, 21.0]), velocities=np.zeros(3),
                 voltages=np.zeros(2), rewards=np.zeros(2), terminated=True, dt=0.2)
    assert criteria.get("final_distance").score(ro, criteria.Task()) == 11.0
    # a deep run's row: the same definition (its greedy rollout NaN padded after leaving)
    config = SimpleNamespace(algo="dqn", integrator="euler", observation="position",
                             reward="R1", seed=0, total_timesteps=10, n_envs=1, target=10.0)
    metrics = dict.fromkeys(("total_reward", "settle_step", "steady_start", "steady_width",
                             "distance_to_target", "terminated"))
    res = SimpleNamespace(config=config, metrics=metrics, trained_steps=10, elapsed_s=1.0,
                          greedy=SimpleNamespace(positions=np.array([0.0, 6.0, 7.5, nan])),
                          learning_curve=np.zeros(0))
    assert result_row(res)["final_distance"] == 2.5

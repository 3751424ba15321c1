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

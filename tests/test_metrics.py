import numpy as np
import pytest

from cartpos.analysis.metrics import (
    converged_after,
    rollout_metrics,
    settle_step,
    steady_state,
    trajectory_metrics,
)
from cartpos.control.controllers import PController
from cartpos.core.dynamics import CartParams
from cartpos.errors import ParameterError
from cartpos.learn.trajectory import rollout


@pytest.mark.parametrize("kp,paper", [(0.2, 35), (0.1, 23)])
def test_p_controller_band_times_match_paper_under_euler(kp, paper):
    ro = rollout(PController(kp), CartParams(), "euler", 50, stop_out_of_bounds=False)
    m = rollout_metrics(ro, 10.0)
    assert m["settle_step_paper"] == paper
    assert m["settle_step"] == paper + 1
    assert m["settle_time_s"] == pytest.approx((paper + 1) * 0.2)


def test_settle_step():
    assert settle_step([0, 5, 9.5, 11, 10], 10.0) == 2
    assert settle_step([0, 5, 9.5, 12, 10], 10.0) == 4
    assert settle_step([0, 5, 12], 10.0) is None
    assert settle_step([9, 11], 10.0, band=1.0) == 0  # closed band


def test_steady_state_examples():
    assert steady_state([0, 2, 4, 6, 8, 10, 8, 10, 8, 10, 8]) == (4, 2)
    assert steady_state([0, 4, 10, 10, 10, 10]) == (2, 1)
    x = [0, 1] + [12, 13, 17] * 4
    assert steady_state(x) == (2, 3)
    assert steady_state([0, 1, 2, 3, 4, 5]) == (None, None)
    assert steady_state([0.0, 10.0, 10.0 + 1e-10, 10.0]) == (1, 1)


def test_trajectory_metrics_paper_r1_cycle():
    x = [0, 2, 4, 6, 8, 10] + [8, 10] * 22 + [8]
    m = trajectory_metrics(x, 10.0, 0.2)
    assert m["steady_start"] == 4 and m["steady_period"] == 2
    assert sorted(m["steady_positions"]) == [8.0, 10.0]
    assert m["steady_width"] == 2.0 and m["distance_to_target"] == 0.0
    assert m["target_in_range"] is True


def test_trajectory_metrics_r2_cycle():
    x = [0, 3, 6, 9, 12, 13, 17] * 1 + [12, 13, 17] * 14
    m = trajectory_metrics(x, 10.0, 0.1)
    assert m["steady_width"] == 5.0 and m["distance_to_target"] == 2.0
    assert m["target_in_range"] is False


def test_accel_and_effort():
    m = trajectory_metrics([0, 8, 10], 10.0, 0.2, voltages=[4, 1], velocities=[0, 40, 10],
                           rewards=[1, 5])
    assert m["peak_acceleration"] == pytest.approx(200.0)
    assert m["control_effort"] == pytest.approx((16 + 1) * 0.2)
    assert m["total_reward"] == 6.0


def test_terminated_trajectory_has_no_steady_state():
    m = trajectory_metrics([0, -10, -20], 10.0, 0.2, x_min=-10, x_max=20)
    assert m["terminated"] and m["steady_start"] is None and m["settle_step"] is None


def test_bad_metric_input():
    with pytest.raises(ParameterError, match="dt must be > 0"):
        trajectory_metrics([0, 1], 10.0, 0.0)
    with pytest.raises(ParameterError, match="band must be >= 0"):
        trajectory_metrics([0, 1], 10.0, 0.2, band=-1)


def test_converged_after():
    c = [-900, -800, -500] + [-468] * 10
    assert converged_after(c) == 3
    assert converged_after([1, 2, 3]) is None
    assert converged_after(np.full(10, 5.0)) == 0


def test_p_controller_clip_and_round():
    p = PController(0.2, 10.0, clip=1.0)
    assert p(0.0, 0.0) == 1.0
    q = PController(0.2, 10.0, levels=(-1.0, 0.0, 1.0, 2.0))
    assert q(0.0, 0.0) == 2.0 and q(9.0, 0) == 0.0
    with pytest.raises(ParameterError, match="kp must be"):
        PController(-1.0)

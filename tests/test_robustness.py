import numpy as np
import pytest

from cartpos.analysis.metrics import rollout_metrics
from cartpos.control.controllers import PController
from cartpos.core.dynamics import CartParams
from cartpos.errors import ParameterError
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig
from cartpos.learn.trajectory import rollout
from cartpos.report.robustness import (
    axis_around,
    default_axes,
    map_rows,
    nominal_index,
    plot_robustness,
    robustness_map,
)

NOMINAL = CartParams()


def test_axes_hold_the_nominal_cart_and_the_papers_cell():
    alphas, betas = default_axes(NOMINAL)
    assert alphas.size == betas.size == 21
    assert alphas[0] == -1.1 and alphas[-1] == -0.9 and alphas[10] == -1.0
    assert betas[0] == 9.0 and betas[-1] == 11.0 and betas[10] == 10.0
    assert -1.01 in alphas  # the paper's last figure
    assert axis_around(-1.0, 0.1, 5).tolist() == [-1.1, -1.05, -1.0, -0.95, -0.9]
    with pytest.raises(ParameterError, match="grid size"):
        axis_around(1.0, 0.1, 0)


def test_nominal_cell_equals_the_nominal_rollout():
    alphas, betas = axis_around(-1.0, 0.1, 3), axis_around(10.0, 0.1, 3)
    m = robustness_map(lambda: PController(0.2), NOMINAL, "euler", alphas, betas, 50,
                       reward="sparse")
    assert nominal_index(m, NOMINAL) == (1, 1)
    ref = rollout_metrics(rollout(PController(0.2), NOMINAL, "euler", 50, reward="sparse"),
                          10.0)
    assert m["settle_step"][1, 1] == ref["settle_step"] == 36  # the paper's "35" + 1
    assert m["total_reward"][1, 1] == ref["total_reward"]
    assert m["settles"][1, 1]
    assert 0.0 <= m["share_settled"] <= 1.0
    assert m["share_settled"] == 1.0  # a P controller tolerates +-10 % on alpha and beta
    assert np.isnan(m["steady_width"]).all()  # it converges, but never repeats exactly


def test_zero_voltage_never_settles():
    alphas, betas = default_axes(NOMINAL, n=5)
    m = robustness_map(lambda: (lambda x, v, k: 0.0), NOMINAL, "exact", alphas, betas, 20)
    assert m["share_settled"] == 0.0
    assert not m["settles"].any() and np.isnan(m["settle_step"]).all()
    # it stays at x = 0: a steady state 10 m from r
    assert (m["steady_width"] == 0.0).all() and (m["distance_to_target"] == 10.0).all()
    assert (m["final_distance"] == 10.0).all()
    rows = map_rows(m, "zero")
    assert len(rows) == 25 and rows[0]["settle_step"] is None and rows[0]["agent"] == "zero"


def test_unstable_cells_are_marked():
    p = NOMINAL.replace(dt=1.9)  # euler needs dt < 2/|alpha|: alpha = -1.1 is unstable
    m = robustness_map(lambda: PController(0.01), p, "euler", [-1.1, -1.0], [10.0], 5)
    assert m["unstable"].tolist() == [[True], [False]]
    assert np.isnan(m["settle_step"][0, 0]) and not m["settles"][0, 0]


def test_r3_agent_is_fragile_as_the_paper_says():
    res = train_reference(TrainConfig(reward="sparse", integrator="paper-code", seed=0))
    alphas, betas = np.array([-1.01, -1.0]), np.array([10.0])
    m = robustness_map(res.policy, NOMINAL, "paper-code", alphas, betas, 50, reward="sparse")
    assert m["settles"][1, 0] and m["settle_step"][1, 0] == 1
    assert m["total_reward"][1, 0] == 250.0  # nominal: at r from the first step on
    assert not m["settles"][0, 0]  # alpha = -1.01: the table no longer fits
    assert m["share_settled"] == 0.5


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_plot_writes_png(tmp_path):
    m = robustness_map(lambda: PController(0.1), NOMINAL, "euler", *default_axes(NOMINAL, 5))
    path = plot_robustness(m, tmp_path / "p.png", "settle_step", title="P", nominal=(-1, 10))
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    assert not list(tmp_path.glob(".*.tmp"))
    plot_robustness(m, tmp_path / "w.png", "steady_width")  # all NaN: still draws
    with pytest.raises(ParameterError, match="no map named 'nope'"):
        plot_robustness(m, tmp_path / "x.png", "nope")
    assert not (tmp_path / "x.png").exists()


# ---------------------------------------------------------------------- the robustness study
def test_the_study_file_is_the_study_of_the_report():
    from cartpos.report.robustness import grid_axes, robustness_study
    from cartpos.study.spec import load_study

    shipped = load_study("robustness")
    made = robustness_study(3)
    assert shipped.eval_carts == made.eval_carts and len(shipped.eval_carts) == 441
    assert [c.config_id for c in shipped.cells] == [c.config_id for c in made.cells]
    alphas, betas = grid_axes(shipped)
    want = default_axes(made.cells[0].config.cart)
    assert alphas.tolist() == want[0].tolist() and betas.tolist() == want[1].tolist()
    assert shipped.seeds == range(3) and shipped.cells[0].config.reward == "sparse"


@pytest.mark.parametrize("integrator", ["paper-code", "euler"])
def test_stored_maps_equal_the_maps_of_the_trained_policies(tmp_path, integrator):
    """The map read from a run's stored eval rollouts is the map of its greedy policy."""
    from cartpos.report.robustness import trained_maps

    tiny = {"samples": 20, "rounds": 5, "steps": 20, "n_train": 1500}
    study, maps = trained_maps(2, integrator, n=5, base=tiny, store=tmp_path / "r.sqlite")
    cell = study.cells[0]
    assert sorted(maps) == [0, 1]
    for seed, stored in maps.items():
        cfg = cell.run_config(seed)
        res = train_reference(cfg)
        direct = robustness_map(res.policy, cfg.cart, integrator, stored["alphas"],
                                stored["betas"], cfg.steps, reward=cfg.reward)
        for key, value in direct.items():
            np.testing.assert_array_equal(np.asarray(stored[key]), np.asarray(value),
                                          err_msg=key)
    # a rerun reads the same maps from the store; the reference engine trains the same
    again = trained_maps(2, integrator, n=5, base=tiny, store=tmp_path / "r.sqlite")[1]
    ref = trained_maps(2, integrator, n=5, base=tiny, engine="reference")[1]
    for other in (again, ref):
        for seed in maps:
            for key in maps[seed]:
                np.testing.assert_array_equal(np.asarray(other[seed][key]),
                                              np.asarray(maps[seed][key]), err_msg=key)

import json
import sys

import numpy as np
import pytest

from cartpos.agents.deep import (
    DeepConfig,
    ObservationScaler,
    deep_available,
    make_env,
    random_baseline,
    require_deep,
)
from cartpos.errors import CartposError, ConfigError, UnknownNameError


def test_config_validates_and_round_trips():
    c = DeepConfig(algo="sac", observation="position-velocity", integrator="exact", seed=3)
    assert c.action_type == "continuous" and c.vmax == 5.0
    assert DeepConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    assert c.replace(algo="dqn").action_type == "discrete"
    with pytest.raises(UnknownNameError, match="deep algorithm 'ppo'"):
        DeepConfig(algo="ppo")
    with pytest.raises(UnknownNameError, match="observation 'speed'"):
        DeepConfig(observation="speed")
    with pytest.raises(ConfigError, match="total_timesteps must be >= 1, got 0"):
        DeepConfig(total_timesteps=0)
    with pytest.raises(ConfigError, match="gamma must lie in"):
        DeepConfig(gamma=1.5)
    with pytest.raises(ConfigError, match="unknown deep config field"):
        c.replace(lr=0.1)


def test_missing_extra_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import now fails
    with pytest.raises(CartposError, match=r"pip install 'cartpos\[deep\]'"):
        require_deep()
    assert not deep_available()


def test_observation_scaling_and_env():
    s = ObservationScaler(DeepConfig(observation="position-velocity"))
    assert s([10.0, 0.0]).tolist() == [0.0, 0.0]
    np.testing.assert_allclose(s([40.0, 150.0]), [1.0, 1.0])  # L = 30 m, L / dt = 150 m/s
    env = make_env(DeepConfig())
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.tolist() == pytest.approx([-1 / 3])
    obs, r, *_ = env.step(10)  # +5 V on paper-code: exactly at r
    assert obs.tolist() == [0.0] and r == 5.0


def test_random_baseline_is_poor_and_deterministic():
    c = DeepConfig()
    a, b = random_baseline(c, episodes=10, seed=1), random_baseline(c, episodes=10, seed=1)
    assert a.tolist() == b.tolist() and a.size == 10
    assert a.mean() < 25.0  # the optimum is 250


@pytest.mark.deep
def test_dqn_learns_the_easy_task():
    pytest.importorskip("stable_baselines3")
    from cartpos.agents.deep import train_dqn

    # paper-code, alpha = -1: +5 V reaches x = r in one step, then 0 V holds it (reward 250)
    c = DeepConfig(total_timesteps=3000, seed=0)
    state = np.random.get_state()[1].copy()  # noqa: NPY002
    res = train_dqn(c)
    assert (np.random.get_state()[1] == state).all()  # noqa: NPY002 (restored)
    base = random_baseline(c, episodes=20).mean()
    total = res.metrics["total_reward"]
    assert total >= base + 100.0, (total, base)
    assert res.metrics["settle_step"] is not None  # ends, and stays, within +-1 m of r
    assert res.learning_curve[-10:].mean() > res.learning_curve[:10].mean() + 50
    assert res.elapsed_s < 60
    small = c.replace(total_timesteps=800, learning_starts=200, seed=5)
    one, two = train_dqn(small), train_dqn(small)  # same seed, same CPU: same result
    assert one.greedy.positions.tolist() == two.greedy.positions.tolist()
    assert one.learning_curve.tolist() == two.learning_curve.tolist()
    rec = res.record()
    assert {"config", "learning_curve", "greedy"} <= set(rec)
    assert {"positions", "voltages", "metrics"} <= set(rec["greedy"])


@pytest.mark.deep
def test_sac_acts_on_a_continuous_voltage():
    pytest.importorskip("stable_baselines3")
    from cartpos.agents.deep import train_sac
    from cartpos.robustness import robustness_map

    res = train_sac(DeepConfig(total_timesteps=300, learning_starts=100, seed=1,
                               observation="position-velocity", integrator="euler"))
    assert res.config.algo == "sac"
    v = res.greedy.voltages
    assert np.all(np.abs(v) <= 5.0) and len(set(np.round(v, 6))) > 3  # not a discrete set
    m = robustness_map(res.policy, res.config.cart, "euler", [-1.0, -0.9], [10.0], 10)
    assert 0.0 <= m["share_settled"] <= 1.0


@pytest.mark.deep
def test_cli_deep_agent_json(capsys):
    pytest.importorskip("stable_baselines3")
    from cartpos.cli.main import main

    code = main(["train", "--agent", "dqn", "--timesteps", "200", "--steps", "10",
                 "--integrator", "euler", "--observation", "position-velocity", "--json"])
    out, _ = capsys.readouterr()
    assert code == 0
    d = json.loads(out)
    assert {"config", "learning_curve", "greedy"} <= set(d)
    assert {"positions", "voltages", "metrics"} <= set(d["greedy"])
    assert d["config"]["algo"] == "dqn" and d["config"]["total_timesteps"] == 200
    assert len(d["greedy"]["positions"]) <= 11
    assert main(["train", "--agent", "dqn", "--seeds", "0:2", "--json"]) == 2
    assert "--seeds is for the tabular agent" in capsys.readouterr().err


def test_study_summary_from_rows():
    from cartpos.agents.deep import study_markdown, summarize_study

    rows = [{"algo": "dqn", "integrator": "euler", "observation": "position-velocity",
             "timesteps": 100, "total_reward": 7.0, "settle_step": s, "final_distance": 0.5,
             "elapsed_s": 2.0} for s in (4, None)]
    (t,) = summarize_study(rows)
    assert t["seeds"] == 2 and t["settled_share"] == 0.5
    assert t["total_reward_median"] == t["total_reward_ci_low"] == t["total_reward_ci_high"] == 7
    assert "| DQN | euler | position-velocity | 100 | 2 | 50% |" in study_markdown([t])

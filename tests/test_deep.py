import json
import sys

import numpy as np
import pytest

from cartpos.deep import (
    DeepConfig,
    ObservationScaler,
    deep_available,
    make_env,
    random_baseline,
    require_deep,
    train_dqn,
)
from cartpos.errors import CartposError, ConfigError, UnknownNameError


def test_config_validates_and_round_trips():
    c = DeepConfig(algo="sac", observation="position-velocity", integrator="exact", seed=3)
    assert c.action_type == "continuous" and c.vmax == 5.0
    assert DeepConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    assert c.replace(algo="dqn").action_type == "discrete"
    with pytest.raises(UnknownNameError, match="deep algorithm 'a2c'"):
        DeepConfig(algo="a2c")
    ppo = DeepConfig.for_algo("ppo", seed=2)
    assert ppo.action_type == "discrete" and ppo.n_envs == 8 and ppo.learning_rate == 3e-4
    assert ppo.total_timesteps == 50_000 and DeepConfig.for_algo("ppo", n_envs=2).n_envs == 2
    with pytest.raises(ConfigError, match="n_envs must be >= 1, got 0"):
        DeepConfig(n_envs=0)
    with pytest.raises(ConfigError, match=r"clip_range must lie in \(0, 1\]"):
        DeepConfig(algo="ppo", clip_range=0.0)
    with pytest.raises(ConfigError, match=r"PPO needs n_steps \* n_envs >= 2, got 1 \* 1"):
        DeepConfig(algo="ppo", n_steps=1)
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
    env = make_env(DeepConfig(integrator="paper-code"))
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.tolist() == pytest.approx([-1 / 3])
    obs, r, *_ = env.step(10)  # +5 V on paper-code: exactly at r
    assert obs.tolist() == [0.0] and r == 5.0


def test_random_baseline_is_poor_and_deterministic():
    c = DeepConfig(integrator="paper-code")
    a, b = random_baseline(c, episodes=10, seed=1), random_baseline(c, episodes=10, seed=1)
    assert a.tolist() == b.tolist() and a.size == 10
    assert a.mean() < 25.0  # the optimum is 250


@pytest.mark.slow
@pytest.mark.deep
def test_dqn_learns_the_easy_task():
    # paper-code, alpha = -1: +5 V reaches x = r in one step, then 0 V holds it (reward 250)
    c = DeepConfig(total_timesteps=3000, seed=0, integrator="paper-code")
    state = np.random.get_state()[1].copy()  # noqa: NPY002
    res = train_dqn(c)
    assert (np.random.get_state()[1] == state).all()  # noqa: NPY002 (restored)
    base = random_baseline(c, episodes=20).mean()
    total = res.metrics["total_reward"]
    assert total >= base + 100.0, (total, base)
    assert res.metrics["settle_step"] is not None  # ends, and stays, within +-1 m of r
    assert res.learning_curve[-10:].mean() > res.learning_curve[:10].mean() + 50
    small = c.replace(total_timesteps=800, learning_starts=200, seed=5)
    one, two = train_dqn(small), train_dqn(small)  # same seed, same CPU: same result
    assert one.greedy.positions.tolist() == two.greedy.positions.tolist()
    assert one.learning_curve.tolist() == two.learning_curve.tolist()
    rec = res.record()
    assert {"config", "learning_curve", "greedy"} <= set(rec)
    assert {"positions", "voltages", "metrics"} <= set(rec["greedy"])


@pytest.mark.slow
@pytest.mark.deep
def test_sac_acts_on_a_continuous_voltage():
    from cartpos.deep import train_sac
    from cartpos.report.robustness import robustness_map

    res = train_sac(DeepConfig(total_timesteps=300, learning_starts=100, seed=1,
                               observation="position-velocity", integrator="euler"))
    assert res.config.algo == "sac"
    v = res.greedy.voltages
    assert np.all(np.abs(v) <= 5.0) and len(set(np.round(v, 6))) > 3  # not a discrete set
    m = robustness_map(res.policy, res.config.cart, "euler", [-1.0, -0.9], [10.0], 10)
    assert 0.0 <= m["share_settled"] <= 1.0


@pytest.mark.deep
@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_cli_deep_agent_json(capsys):
    from cartpos.cli.main import main

    code = main(["train", "--agent", "dqn", "--timesteps", "200", "--steps", "10",
                 "--integrator", "euler", "--observation", "position-velocity", "--json",
                 "--n-envs", "2"])
    out, _ = capsys.readouterr()
    assert code == 0
    d = json.loads(out)
    assert {"config", "learning_curve", "greedy"} <= set(d)
    assert {"positions", "voltages", "metrics"} <= set(d["greedy"])
    assert d["config"]["algo"] == "dqn" and d["config"]["total_timesteps"] == 200
    assert d["config"]["n_envs"] == 2
    assert len(d["greedy"]["positions"]) <= 11
    assert main(["train", "--agent", "dqn", "--seeds", "0:2", "--json"]) == 2
    assert "--seeds is for the tabular agent" in capsys.readouterr().err


def test_study_summary_from_rows():
    from cartpos.deep import study_markdown, summarize_study

    rows = [{"algo": "dqn", "integrator": "euler", "observation": "position-velocity",
             "timesteps": 100, "total_reward": 7.0, "settle_step": s, "final_distance": 0.5,
             "elapsed_s": 2.0} for s in (4, None)]
    (t,) = summarize_study(rows)
    assert t["seeds"] == 2 and t["settled_share"] == 0.5
    assert t["total_reward_median"] == t["total_reward_ci_low"] == t["total_reward_ci_high"] == 7
    # 1 of 2 seeds: the Clopper-Pearson interval, the beta quantiles
    from scipy.stats import beta

    assert (t["settled_share_ci_low"], t["settled_share_ci_high"]) == pytest.approx(
        (beta.ppf(0.025, 1, 2), beta.ppf(0.975, 2, 1)), rel=1e-9)
    assert ("| DQN | euler | position-velocity | 100 | 2 | 50 [1.26, 98.7] % | 7 [7, 7] | "
            "0.5 [0.5, 0.5] | 2 |") in study_markdown([t])


@pytest.mark.deep
def test_vec_env_adapter_matches_single_envs():
    from cartpos.deep import make_vec_env

    c = DeepConfig(n_envs=3, integrator="euler", observation="position-velocity", horizon=12)
    venv = make_vec_env(c)
    singles = [make_env(c) for _ in range(3)]
    obs = venv.reset()
    assert obs.dtype == np.float32 and obs.shape == (3, 2)
    assert obs.tobytes() == np.stack([e.reset(seed=0)[0] for e in singles]).tobytes()
    rng = np.random.default_rng(4)
    ends, finished = {"terminated": 0, "truncated": 0}, []
    for _ in range(60):
        actions = rng.integers(0, 11, size=3)
        obs, rewards, dones, infos = venv.step(actions)
        assert rewards.dtype == np.float32
        for i, env in enumerate(singles):
            o, r, term, trunc, _ = env.step(int(actions[i]))
            assert np.float32(r) == rewards[i] and dones[i] == (term or trunc)
            assert infos[i]["TimeLimit.truncated"] == (trunc and not term)
            if term or trunc:
                ends["terminated" if term else "truncated"] += 1
                finished.append(env.returns[-1])
                assert infos[i]["terminal_observation"].tobytes() == o.tobytes()
                o, _ = env.reset()
            assert obs[i].tobytes() == o.tobytes()
    assert min(ends.values()) > 0
    assert venv.returns == finished  # in the order the episodes ended
    assert venv.get_attr("render_mode") == [None] * 3 and venv.env_is_wrapped(object) == [False] * 3


@pytest.mark.slow
@pytest.mark.deep
def test_training_on_the_vector_env_equals_sb3_on_the_single_env():
    import stable_baselines3 as sb3
    import torch

    from cartpos.deep import build_model

    c = DeepConfig(total_timesteps=700, learning_starts=200, seed=3, integrator="euler",
                   observation="position-velocity")
    res = train_dqn(c)  # through the native vector env (n_envs = 1)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        env = make_env(c)
        model = build_model(c, env, sb3)  # SB3 wraps the single env in its DummyVecEnv
        model.learn(total_timesteps=c.total_timesteps)
    finally:
        torch.set_num_threads(threads)
    mine, theirs = res.model.policy.state_dict(), model.policy.state_dict()
    assert all(torch.equal(mine[k], theirs[k]) for k in theirs)
    assert res.learning_curve.tolist() == env.returns


@pytest.mark.slow
@pytest.mark.deep
def test_ppo_learns_the_easy_task_on_several_envs():
    from cartpos.deep import train_ppo

    c = DeepConfig.for_algo("ppo", total_timesteps=4096, n_envs=8, n_steps=64,
                            learning_rate=1e-3, seed=0, integrator="paper-code")
    res = train_ppo(c)
    assert res.config.algo == "ppo" and res.model.n_envs == 8
    assert set(res.greedy.voltages.tolist()) <= set(c.voltages)
    assert res.metrics["total_reward"] >= random_baseline(c, episodes=20).mean() + 100.0
    assert res.learning_curve[-10:].mean() > res.learning_curve[:10].mean()
    again = train_ppo(c.replace(total_timesteps=1024))
    once_more = train_ppo(c.replace(total_timesteps=1024))
    assert again.learning_curve.tolist() == once_more.learning_curve.tolist()


@pytest.mark.slow
@pytest.mark.deep
def test_beyond_deep_section_is_over_seeds_with_intervals(tmp_path):
    from cartpos.core.dynamics import CartParams
    from cartpos.report import beyond
    from cartpos.report.robustness import default_axes

    cart = CartParams()
    setups = (("dqn", "paper-code", "position", 300), ("ppo", "paper-code", "position", 256))
    rows, summary, maps = beyond._deep_runs(2, default_axes(cart, n=3), cart, setups)
    assert [(r["algo"], r["seed"]) for r in rows] == [("dqn", 0), ("dqn", 1), ("ppo", 0),
                                                      ("ppo", 1)]
    assert [r["n_envs"] for r in rows] == [1, 1, 8, 8]
    assert rows[2]["trained_steps"] == 2048  # one whole PPO rollout of 256 steps x 8 envs
    assert set(maps) == {("paper-code", f"{a} position seed {s}") for a in ("DQN", "PPO")
                         for s in (0, 1)}
    assert [(s["agent"], s["seeds"]) for s in summary] == [("DQN position", 2),
                                                           ("PPO position", 2)]
    for s in summary:
        mine = [r["total_reward"] for r in rows if r["algo"] == s["algo"]]
        assert s["total_reward_median"] == np.median(mine)
        assert min(mine) <= s["total_reward_ci_low"] <= s["total_reward_ci_high"] <= max(mine)
        assert s["share_settled_ci_low"] <= s["share_settled_median"] <= \
            s["share_settled_ci_high"]
    result = beyond.beyond_the_paper(tmp_path, 1, ("paper-code",), quick=True)
    result["deep"] = {"rows": rows, "summary": summary, "seeds": 2}
    md = beyond.beyond_markdown(result)
    assert "median over 2 seeds [95 % bootstrap interval]" in md
    ppo = summary[1]
    assert (f"| PPO position | paper-code | 2048 | 2 | {100 * ppo['settled_share']:.3g} "
            f"[{100 * ppo['settled_share_ci_low']:.3g}, ") in md


@pytest.mark.deep
def test_deep_seed_study_runs_through_the_store_with_the_old_numbers(tmp_path):
    """Deep runs go through the study runner; a rerun reads them back without training."""
    from cartpos.learn.train_config import PAPER_RUNS, TrainConfig
    from cartpos.report.beyond import _deep_runs
    from cartpos.report.robustness import default_axes
    from cartpos.study.store import count_runs

    cart = TrainConfig(**PAPER_RUNS["R3"]).cart
    grid = default_axes(cart, n=3)
    setups = (("dqn", "paper-code", "position", 300),)
    store = tmp_path / "deep.sqlite"
    rows, summary, maps = _deep_runs(1, grid, cart, setups, workers=1, store=store)
    assert count_runs(store) == 1 and len(summary) == 1
    (row,) = rows
    # known values of the code before deep runs went through the runner (beyond._deep_task)
    old = {"agent": "DQN position", "algo": "dqn", "integrator": "paper-code", "seed": 0,
           "timesteps": 300, "trained_steps": 300, "total_reward": 0.0, "settle_step": None,
           "terminated": True, "final_distance": 14.0, "tail_width": 24.0,
           "final_return": 4.5, "share_settled": 0.0}
    assert {k: row[k] for k in old} == old
    (mp,) = maps.values()
    assert mp["settle_step"].shape == (3, 3) and not mp["settles"].any()
    again = _deep_runs(1, grid, cart, setups, workers=1, store=store)
    assert again[0] == rows  # read from the store: the same row, times included


@pytest.mark.slow
@pytest.mark.deep
def test_training_leaves_no_sb3_folder_in_the_temp_dir(tmp_path, monkeypatch):
    # SB3's default logger makes an empty SB3-<date> folder per learn(), even at verbose=0
    import tempfile

    from cartpos.deep import train_dqn

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    train_dqn(DeepConfig(total_timesteps=64, learning_starts=32, seed=0))
    assert list(tmp_path.iterdir()) == []

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cartpos
from cartpos.envs.env import CART_COLOUR, OFF_TRACK_COLOUR, CartPositionEnv
from cartpos.envs.vector_env import CartPositionVectorEnv
from cartpos.errors import ConfigError, ParameterError, UnknownNameError, UnstableStepError


@pytest.mark.parametrize("integrator", cartpos.INTEGRATORS)
@pytest.mark.parametrize("observation", ["position", "position-velocity"])
@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
def test_check_env_every_variant(integrator, observation, action_type):
    env = gym.make(cartpos.ENV_ID, integrator=integrator, observation=observation,
                   action_type=action_type, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)


def test_registered_on_import():
    assert cartpos.ENV_ID in gym.envs.registry


def test_default_actions_map_to_integer_volts():
    env = CartPositionEnv(integrator="paper-code")
    assert env.action_space.n == 11
    assert [env.voltage_of(i) for i in range(11)] == [float(i - 5) for i in range(11)]


def test_step_matches_dynamics_and_reward():
    env = CartPositionEnv(integrator="paper-code", reward="sparse")
    env.reset(seed=1)
    obs, r, term, trunc, info = env.step(9)  # V = +4
    assert obs.tolist() == [8.0] and info["velocity"] == 40.0 and info["voltage"] == 4.0
    assert r == 0.0 and not term and not trunc
    obs, r, *_ = env.step(6)  # V = +1 -> 8 + 2 = 10
    assert obs.tolist() == [10.0] and r == 5.0


def test_termination_and_truncation():
    env = CartPositionEnv(integrator="paper-code", horizon=3)
    env.reset()
    _, _, term, trunc, _ = env.step(0)  # -10: still inside (closed bound)
    assert not term
    _, _, term, trunc, _ = env.step(0)  # -20: out
    assert term and not trunc
    env.reset()
    for _ in range(2):
        *_, trunc, _ = env.step(5)
        assert not trunc
    *_, term, trunc, _ = env.step(5)
    assert trunc and not term


def test_fine_voltage_grid_and_continuous():
    env = CartPositionEnv(voltages=cartpos.voltage_grid(5, 0.1))
    assert env.action_space.n == 101 and env.voltage_of(51) == pytest.approx(0.1)
    c = CartPositionEnv(action_type="continuous", integrator="paper-code")
    c.reset()
    obs, *_ = c.step(np.array([1.0], dtype=np.float32))
    assert obs[0] == pytest.approx(10.0)


def test_position_velocity_observation():
    env = CartPositionEnv(observation="position-velocity", integrator="euler")
    env.reset()
    obs, *_ = env.step(10)
    assert obs.shape == (2,) and obs[1] == pytest.approx(10.0)


def test_render_modes():
    env = CartPositionEnv(render_mode="rgb_array")
    env.reset()
    frame = env.render()
    assert frame.shape == (120, 600, 3) and frame.dtype == np.uint8
    assert (frame == (0, 160, 0)).all(axis=2).any()  # the target line is drawn
    txt = CartPositionEnv(render_mode="ansi")
    txt.reset()
    line = txt.render()
    assert "x=+0.000 m" in line and "#" in line and "|" in line


@pytest.mark.parametrize("kwargs,err,match", [
    ({"reward": "R9"}, UnknownNameError, "unknown reward"),
    ({"integrator": "rk4"}, UnknownNameError, "unknown integrator"),
    ({"observation": "pixels"}, UnknownNameError, "unknown observation"),
    ({"horizon": 0}, ConfigError, "horizon must be a positive integer or None, got 0"),
    ({"horizon": True}, ConfigError, "horizon must be a positive integer or None, got True"),
    ({"horizon": 2.5}, ConfigError, "horizon must be a positive integer or None, got 2.5"),
    ({"integrator": "euler", "dt": 2.0}, UnstableStepError, "unstable"),
    ({"render_mode": "human"}, UnknownNameError, "render mode"),
    ({"voltages": (-1, 0, 1, 1)}, ConfigError, r"voltages must be distinct, got 1.0 twice"),
    ({"voltages": (0, 0.0)}, ConfigError, "voltages must include a nonzero voltage"),
    ({"voltages": (0,)}, ConfigError, "voltages must include a nonzero voltage"),
    ({"voltages": (2.0,)}, ConfigError, "voltages must be at least two distinct"),
    ({"voltages": 5}, ConfigError, "voltages must be a sequence of numbers .V., got 5"),
    ({"voltages": "ab"}, ConfigError, "voltages must be a sequence of numbers .V., got 'ab'"),
    ({"voltages": ("a", 1)}, ConfigError, "every entry of voltages must be a number, got 'a'"),
    ({"voltages": (1, float("nan"))}, ConfigError, "every entry of voltages must be finite"),
    ({"target": 25.0}, ParameterError, r"target must lie .*\[-10.0, 20.0\], got 25.0"),
    ({"target": -10.5}, ParameterError, r"target must lie .*, got -10.5"),
    ({"x0": 30.0}, ParameterError, "x0 must lie within the bounds"),
    ({"speed": 3}, ConfigError, "unknown environment argument.s. 'speed'"),
])
def test_bad_env_arguments(kwargs, err, match):
    with pytest.raises(err, match=match):
        CartPositionEnv(**kwargs)
    with pytest.raises(err, match=match):  # the vector env takes the same arguments
        CartPositionVectorEnv(num_envs=2, **kwargs)


def test_invalid_action():
    env = CartPositionEnv()
    env.reset()
    with pytest.raises(ConfigError, match="action 11 is not in"):
        env.step(11)
    with pytest.raises(ConfigError, match=r"action 1\.5 is not in"):
        env.step(1.5)
    c = CartPositionEnv(action_type="continuous")
    c.reset()
    with pytest.raises(ConfigError, match="must be one finite number"):
        c.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ConfigError, match="must be one finite number"):
        c.step(np.array([0.1, 0.2], dtype=np.float32))


# ---------------------------------------------------------------- Gymnasium conventions
def _episode_length(env, action) -> tuple[int, bool, bool]:
    env.reset(seed=0)
    n = 0
    while True:
        _, _, term, trunc, _ = env.step(action)
        n += 1
        if term or trunc:
            return n, term, trunc


def test_time_limit_lives_on_the_spec():
    assert gym.spec(cartpos.ENV_ID).max_episode_steps == 50
    env = gym.make(cartpos.ENV_ID, integrator="paper-code")
    assert env.spec.max_episode_steps == 50
    assert _episode_length(env, 5) == (50, False, True)  # V = 0 keeps the cart at 0
    longer = gym.make(cartpos.ENV_ID, integrator="paper-code", max_episode_steps=100)
    assert _episode_length(longer, 5) == (100, False, True)
    own = gym.make(cartpos.ENV_ID, integrator="paper-code", horizon=7)
    assert _episode_length(own, 5) == (7, False, True)
    bare = CartPositionEnv(integrator="paper-code")  # no TimeLimit: no truncation
    bare.reset()
    assert not any(bare.step(5)[3] for _ in range(80))


def test_observation_bounds_known_answer_and_attained():
    # paper-code, alpha = -1: v' = 10 V, so |v| <= 50 m/s and a step moves at most 10 m
    env = CartPositionEnv(integrator="paper-code", observation="position-velocity")
    np.testing.assert_allclose(env.observation_space.low, [-20.0, -50.0], rtol=1e-7)
    np.testing.assert_allclose(env.observation_space.high, [30.0, 50.0], rtol=1e-7)
    obs, _ = env.reset(options={"x0": -10.0})
    obs, _, term, _, _ = env.step(0)  # -5 V from the left end: x = -20, the extreme
    assert term and obs.tolist() == [-20.0, -50.0] and env.observation_space.contains(obs)


def _random_config(rng, integrator):
    alpha = -float(rng.uniform(0.05, 1.9 if integrator == "paper-code" else 60.0))
    limit = 2.0 / abs(alpha)
    dt = float(rng.uniform(0.01, 2.0))
    if integrator in ("euler", "semi-implicit"):
        dt = float(rng.uniform(0.01, 0.999)) * limit
    x_min = float(rng.uniform(-50, 0))
    x_max = x_min + float(rng.uniform(0.5, 60))
    return dict(integrator=integrator, alpha=alpha, beta=float(rng.uniform(0.1, 1000)), dt=dt,
                x_min=x_min, x_max=x_max, target=float(rng.uniform(x_min, x_max)),
                x0=float(rng.uniform(x_min, x_max)), v0=float(rng.uniform(-5000, 5000)),
                observation="position-velocity")


@pytest.mark.parametrize("integrator", cartpos.INTEGRATORS)
def test_observations_stay_in_the_space_for_legal_configs(integrator):
    rng = np.random.default_rng(np.random.SeedSequence(12))
    configs = [_random_config(rng, integrator) for _ in range(40)]
    configs.append(dict(integrator=integrator, v0=5000.0, observation="position-velocity",
                        dt=1.0 if integrator in ("exact", "paper-code") else 0.2))
    configs.append(dict(integrator="exact", alpha=-50.0, beta=1000.0, dt=1.0,
                        observation="position-velocity"))
    for kw in configs:
        for action_type in ("discrete", "continuous"):
            env = CartPositionEnv(action_type=action_type, **kw)
            env.action_space.seed(int(rng.integers(1 << 30)))
            # a bang-bang run at the speed bound, then random actions
            top = env.settings.start_speed_limit
            for start in (None, {"v0": top}, {"v0": -top}):
                obs, _ = env.reset(options=start)
                assert env.observation_space.contains(obs), (kw, obs)
                for k in range(200):
                    a = env.action_space.sample() if k % 2 else (
                        env.action_space.n - 1 if action_type == "discrete"
                        else np.ones(1, np.float32))
                    obs, _, term, _, _ = env.step(a)
                    assert env.observation_space.contains(obs), (kw, start, k, obs)
                    if term:
                        break


def test_continuous_actions_are_clipped_as_pendulum():
    env = CartPositionEnv(action_type="continuous", integrator="paper-code")
    assert env.voltage_of(np.array([2.0], np.float32)) == env.voltage_of(np.array([1.0])) == 5.0
    assert env.voltage_of(np.array([-7.0], np.float32)) == -5.0
    assert env.voltage_of(0.5) == 2.5
    env.reset()
    obs, *_ = env.step(np.array([3.0], dtype=np.float32))
    assert obs.tolist() == [10.0]


def test_step_after_termination_warns_once():
    env = CartPositionEnv(integrator="paper-code")
    env.reset()
    env.step(0)  # -10: on the closed bound
    _, _, term, _, _ = env.step(0)  # -20: off the track
    assert term
    with pytest.warns(UserWarning, match="already returned terminated = True"):
        env.step(5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(5)  # only once per episode
        env.reset()
        env.step(5)  # a new episode: no warning


def test_reset_options_x0_v0():
    env = CartPositionEnv(integrator="paper-code", observation="position-velocity")
    obs, info = env.reset(options={"x0": 4.0, "v0": -20.0})
    assert obs.tolist() == [4.0, -20.0] and info["velocity"] == -20.0
    obs, *_ = env.step(6)  # v' = -20 + (20 + 10) = 10, x' = 4 + 0.2 * 10
    assert obs.tolist() == [6.0, 10.0]
    obs, _ = env.reset(options={"x0": 1.5})
    assert obs.tolist() == [1.5, 0.0]
    obs, _ = env.reset()  # options apply to that episode only
    assert obs.tolist() == [0.0, 0.0]


@pytest.mark.parametrize("options,match", [
    ({"x": 1.0}, r"unknown reset option.s. 'x'; allowed: 'x0', 'v0'"),
    ({"x0": 1.0, "low": 0}, r"unknown reset option.s. 'low'"),
    ({"x0": 25.0}, r"reset option x0 must lie on the track \[-10.0, 20.0\] m, got 25.0"),
    ({"x0": "far"}, "reset option x0 must be a number, got 'far'"),
    ({"v0": float("inf")}, "reset option v0 must be finite"),
    ({"v0": 51.0}, r"reset option v0 must lie within \+-50 m/s"),
    ([("x0", 1.0)], "reset options must be a dict"),
])
def test_bad_reset_options(options, match):
    env = CartPositionEnv(integrator="paper-code")
    with pytest.raises(ConfigError, match=match):
        env.reset(options=options)


def test_render_off_track_and_fps():
    env = CartPositionEnv(integrator="paper-code", render_mode="rgb_array")
    env.reset()
    on = env.render()
    assert (on == CART_COLOUR).all(axis=2).any() and not (on == OFF_TRACK_COLOUR).all(axis=2).any()
    for _ in range(3):
        env.step(10)  # x = 10, 20 (on the closed bound), 30: past the right end
    off = env.render()
    red = (off == OFF_TRACK_COLOUR).all(axis=2)
    assert red.any() and not (off == CART_COLOUR).all(axis=2).any()
    assert red[:, off.shape[1] // 2:].any() and not red[:, : off.shape[1] // 2].any()
    txt = CartPositionEnv(integrator="paper-code", render_mode="ansi")
    txt.reset()
    assert "OFF TRACK" not in txt.render()
    txt.step(0)
    txt.step(0)
    line = txt.render()
    assert line.startswith("<#") and "OFF TRACK" in line and "x=-20.000 m" in line
    assert gym.make(cartpos.ENV_ID).metadata["render_fps"] == 5.0
    assert gym.make(cartpos.ENV_ID, dt=0.1).metadata["render_fps"] == 10.0
    assert CartPositionEnv(dt=0.25).metadata["render_fps"] == 4.0
    assert CartPositionEnv.metadata["render_fps"] == 5  # the class default is untouched


@pytest.mark.parametrize("integrator", cartpos.INTEGRATORS)
@pytest.mark.parametrize("observation", ["position", "position-velocity"])
@pytest.mark.parametrize("action_type", ["discrete", "continuous"])
@pytest.mark.deep
def test_sb3_check_env_every_variant(integrator, observation, action_type):
    from stable_baselines3.common import env_checker as sb3_checker

    env = gym.make(cartpos.ENV_ID, integrator=integrator, observation=observation,
                   action_type=action_type)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(env.unwrapped, warn=True)


def test_envs_pickle_mid_episode():
    import pickle

    env = gym.make(cartpos.ENV_ID, integrator="exact", reward="tent")
    env.reset(seed=3)
    env.step(7)
    twin = pickle.loads(pickle.dumps(env))
    assert [twin.step(a)[:4] for a in (2, 9, 4)] == [env.step(a)[:4] for a in (2, 9, 4)]
    vec = CartPositionVectorEnv(num_envs=2, reward="math:atan2")
    vec.reset()
    vec.step(np.array([3, 8]))
    vtwin = pickle.loads(pickle.dumps(vec))
    a = np.array([10, 1])
    assert [x.tobytes() for x in vtwin.step(a)[:4]] == [x.tobytes() for x in vec.step(a)[:4]]


def test_docstring_examples_run():
    import doctest

    import cartpos.envs.env
    import cartpos.envs.vector_env
    import cartpos.envs.wrappers

    for module in (cartpos.envs.env, cartpos.envs.vector_env, cartpos.envs.wrappers):
        result = doctest.testmod(module)
        assert result.attempted > 0 and result.failed == 0, module

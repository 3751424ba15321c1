import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cartpos
from cartpos.env import CartPositionEnv
from cartpos.errors import ConfigError, UnknownNameError, UnstableStepError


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
    ({"horizon": 0}, ConfigError, "horizon must be a positive integer"),
    ({"integrator": "euler", "dt": 2.0}, UnstableStepError, "unstable"),
    ({"render_mode": "human"}, UnknownNameError, "render mode"),
])
def test_bad_env_arguments(kwargs, err, match):
    with pytest.raises(err, match=match):
        CartPositionEnv(**kwargs)


def test_invalid_action():
    env = CartPositionEnv()
    env.reset()
    with pytest.raises(ConfigError, match="action 11 is not in"):
        env.step(11)

"""The SB3 adapter built from env arguments or a vector env, with complete infos (issue 21)."""

import ast
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import cartpos
from cartpos.envs.env import ENV_VEL_ID
from cartpos.envs.vector_env import INFO_KEYS, CartPositionVectorEnv
from cartpos.envs.wrappers import ScaleObservation
from cartpos.errors import ConfigError

pytestmark = pytest.mark.deep  # every test here runs the stable-baselines3 adapter


@pytest.fixture
def CartposVecEnv():
    """The adapter class, imported only when the test runs (it imports stable-baselines3)."""
    from cartpos.deep.vecenv import CartposVecEnv

    return CartposVecEnv


def _run_against_singles(venv, singles, steps=70, seed=0):
    """Step the adapter and single envs alike; compare obs, rewards, dones and every info."""
    n = venv.num_envs
    venv.seed(seed)
    obs = venv.reset()
    want = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    assert obs.tobytes() == want.tobytes()
    assert venv.reset_infos[1] == {k: singles[1].reset(seed=seed + 1)[1][k] for k in INFO_KEYS}
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(steps):
        actions = rng.integers(0, 11, size=n)
        obs, rewards, dones, infos = venv.step(actions)
        for i, env in enumerate(singles):
            o, r, term, trunc, info = env.step(int(actions[i]))
            assert np.float32(r) == rewards[i] and dones[i] == (term or trunc)
            assert {k: infos[i][k] for k in INFO_KEYS} == {k: info[k] for k in INFO_KEYS}
            assert infos[i]["TimeLimit.truncated"] == (trunc and not term)
            if term or trunc:
                ends += 1
                assert infos[i]["terminal_observation"].tobytes() == o.tobytes()
                o, start_info = env.reset()
                assert venv.reset_infos[i] == {k: start_info[k] for k in INFO_KEYS}
            assert obs[i].tobytes() == o.tobytes()
    assert ends > 0


def test_adapter_from_env_arguments_has_complete_infos(CartposVecEnv):
    kw = dict(reward="tent", x0_range=(-5.0, 15.0), dtype="float32")
    venv = CartposVecEnv(num_envs=3, observation="position-velocity", **kw)
    assert venv.observation_space.dtype == np.float32
    singles = [gym.make(ENV_VEL_ID, **kw) for _ in range(3)]  # the spec's 50-step limit
    _run_against_singles(venv, singles)


def test_adapter_from_a_vector_env_scaled(CartposVecEnv):
    base = CartPositionVectorEnv(num_envs=2, integrator="exact", max_episode_steps=20,
                                 autoreset_mode=AutoresetMode.SAME_STEP,
                                 observation="position-velocity", v0_range=(-3.0, 3.0))
    venv = CartposVecEnv(base, scale_observations=True)
    assert venv.venv is base
    singles = [ScaleObservation(gym.make(cartpos.ENV_ID, integrator="exact",
                                         max_episode_steps=20, v0_range=(-3.0, 3.0),
                                         observation="position-velocity"))
               for _ in range(2)]
    assert venv.observation_space == singles[0].observation_space
    _run_against_singles(venv, singles, seed=4)


def test_adapter_refuses_what_it_cannot_use(CartposVecEnv):
    base = CartPositionVectorEnv(num_envs=2)
    with pytest.raises(ConfigError, match="needs a vector env in SAME_STEP autoreset mode"):
        CartposVecEnv(base)
    with pytest.raises(ConfigError, match="not both"):
        CartposVecEnv(CartPositionVectorEnv(num_envs=2, autoreset_mode="SameStep"),
                      reward="tent")
    with pytest.raises(ConfigError, match="takes a DeepConfig, a CartPositionVectorEnv or None"):
        CartposVecEnv("cartpos/CartPosition-v0")
    with pytest.raises(ConfigError, match="unknown environment argument"):
        CartposVecEnv(num_envs=2, speed=3)


@pytest.mark.deep
@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_sb3_trains_on_the_adapter_from_arguments(CartposVecEnv):
    import stable_baselines3 as sb3

    venv = CartposVecEnv(num_envs=4, observation="position-velocity", dtype="float32",
                         scale_observations=True, x0_range=(-10.0, 20.0))
    model = sb3.PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0,
                    device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256


@pytest.mark.slow
def test_deep_modules_import_without_a_circle():
    # vecenv no longer imports envs (which imports vecenv lazily): each imports alone
    for first in ("cartpos.deep.vecenv", "cartpos.deep.make_envs",
                  "cartpos.deep.scaling"):
        out = subprocess.run([sys.executable, "-c", f"import {first}"], capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, out.stderr
    tree = ast.parse(open(sys.modules["cartpos.deep.vecenv"].__file__).read())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert "cartpos.deep.scaling" in imported
    assert "cartpos.deep.make_envs" not in imported

"""Honest spec and arguments (issue 29): the reward threshold follows the task, ``gamma``
needs a potential, the hidden-velocity warning comes once per process at the user's line,
built-in reward names are case-insensitive."""

import json
import pickle
import subprocess
import sys
import textwrap

import gymnasium as gym
import pytest

import cartpos
from cartpos.control.optimal import best_total_reward
from cartpos.core.dynamics import CartParams
from cartpos.envs.env import ENV_VEL_ID, REWARD_THRESHOLD, CartPositionEnv
from cartpos.envs.vector_env import CartPositionVectorEnv
from cartpos.errors import ConfigError
from cartpos.rewards import canonical_reward

ID = cartpos.ENV_ID


def threshold(**kwargs):
    return gym.make(ENV_VEL_ID, **kwargs).spec.reward_threshold


def test_reward_threshold_follows_reward_integrator_and_horizon():
    assert threshold() == REWARD_THRESHOLD == 207.0  # 90% of the proven 230 (R3, euler)
    # paper-code, R3: +5 V reaches the target (x = 10) in one step and V = 0 keeps it there:
    # 5 per step; 250 over 50 steps, 100 over 20
    assert threshold(integrator="paper-code") == pytest.approx(0.9 * 250)
    assert threshold(integrator="paper-code", horizon=20) == pytest.approx(0.9 * 100)
    assert gym.make(ENV_VEL_ID, integrator="paper-code", max_episode_steps=20
                    ).spec.reward_threshold == pytest.approx(0.9 * 100)
    # shaping with gamma = 1 telescopes: 250 + Phi(x_50) - Phi(x_0) = 250 + 0 + 10
    assert threshold(integrator="paper-code", reward="tent", potential="-abs(x - r)",
                     gamma=1.0) == pytest.approx(0.9 * 260)
    best = best_total_reward(CartParams(), "euler", "quadratic")
    assert best.proven and best.value < 0
    assert threshold(reward="R1") == pytest.approx(1.1 * best.value)  # 10% below: attainable
    assert threshold(reward="R1") < best.value


def test_reward_threshold_is_none_where_no_optimum_is_proven():
    assert threshold(x0_range=(-5.0, 5.0)) is None  # a distribution of starts
    assert threshold(action_type="continuous") is None
    assert threshold(reward="expr:-(x_next - r)**2") is None  # beam search: not proven
    assert gym.make(ENV_VEL_ID, max_episode_steps=-1).spec.reward_threshold is None
    assert gym.make(ENV_VEL_ID).unwrapped.spec.reward_threshold is None  # no time limit


def test_vector_env_threshold_and_specs_that_copy_and_pickle():
    envs = gym.make_vec(ENV_VEL_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        integrator="paper-code", max_episode_steps=20)
    assert envs.spec.reward_threshold == pytest.approx(0.9 * 100)
    env = gym.make(ID, integrator="paper-code", horizon=20)
    assert pickle.loads(pickle.dumps(env)).spec.reward_threshold == pytest.approx(90.0)
    assert json.loads(env.spec.to_json())["reward_threshold"] == pytest.approx(90.0)
    spec = env.spec
    spec.reward_threshold = 12.5  # assigning fixes it
    assert spec.reward_threshold == 12.5


def test_gamma_without_a_potential_is_refused():
    for make in (lambda **k: CartPositionEnv(**k),
                 lambda **k: CartPositionVectorEnv(num_envs=2, **k)):
        with pytest.raises(ConfigError, match=r"^gamma=0.99 is the discount of a shaping "
                                              r"potential; pass potential= too"):
            make(gamma=0.99)
    assert CartPositionEnv(potential="-abs(x - r)").settings.gamma == 0.9  # the default
    assert CartPositionEnv(potential="-abs(x - r)", gamma=0.5).settings.gamma == 0.5
    assert CartPositionEnv().settings.gamma is None


def test_builtin_reward_names_are_case_insensitive():
    assert canonical_reward("Sparse") == canonical_reward("SPARSE") == "sparse"
    assert canonical_reward("Quadratic") == "quadratic" and canonical_reward("r2") == "tent"
    env = gym.make(ENV_VEL_ID, reward="Sparse")
    assert env.unwrapped.settings.reward == "Sparse"
    assert env.spec.reward_threshold == REWARD_THRESHOLD
    from cartpos.errors import UnknownNameError
    from cartpos.rewards import register_reward
    with pytest.raises(UnknownNameError, match="reward name 'Tent' is built in"):
        register_reward("Tent", lambda x, r: 0.0)


def test_hidden_velocity_warns_once_per_process_at_the_users_line():
    code = textwrap.dedent("""
        import warnings
        import gymnasium as gym
        import cartpos
        warnings.simplefilter("always")
        with warnings.catch_warnings(record=True) as record:
            gym.make("cartpos/CartPosition-v0")
            gym.make("cartpos/CartPosition-v0", integrator="exact")
            gym.make_vec("cartpos/CartPosition-v0", num_envs=2,
                         vectorization_mode="vector_entry_point")
            cartpos.CartPositionEnv(integrator="semi-implicit")
        hidden = [w for w in record if "hides the cart's velocity" in str(w.message)]
        print(len(hidden), hidden[0].filename, hidden[0].lineno)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["1", "<string>", "7"]  # once, at the gym.make line of the script

import itertools

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import cartpos
from cartpos.envs.vector_env import CartPositionVectorEnv
from cartpos.envs.vector_rewards import array_reward
from cartpos.errors import ConfigError

ID = cartpos.ENV_ID
REWARDS = ("quadratic", "tent", "sparse", "math:atan2")  # the last: a module:function reward


def make_native(n, mode=AutoresetMode.NEXT_STEP, **kw):
    return gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=mode, **kw)


def make_sync(n, mode=AutoresetMode.NEXT_STEP, **kw):
    return gym.make_vec(ID, num_envs=n, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **kw)


def bits(a):
    a = np.asarray(a)
    return a.dtype.str, a.shape, a.tobytes()


def assert_same_info(a, b):
    assert set(a) == set(b)
    for key in a:
        if isinstance(a[key], dict):
            assert_same_info(a[key], b[key])
        elif a[key].dtype == object:
            assert [None if u is None else bits(u) for u in a[key]] == \
                [None if w is None else bits(w) for w in b[key]], key
        else:
            assert bits(a[key]) == bits(b[key]), (key, a[key], b[key])


def run_parity(mode, n=5, steps=120, seed=0, **kw):
    """Step the native and the sync vector env on one random action sequence; count ends."""
    native, sync = make_native(n, mode, **kw), make_sync(n, mode, **kw)
    assert isinstance(native, CartPositionVectorEnv) and isinstance(native, VectorEnv)
    assert native.single_observation_space == sync.single_observation_space
    assert native.action_space == sync.action_space
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    (o1, i1), (o2, i2) = native.reset(seed=seed), sync.reset(seed=seed)
    assert bits(o1) == bits(o2)
    assert_same_info(i1, i2)
    ends = np.zeros(2, dtype=int)
    for t in range(steps):
        if native.single_action_space.shape == ():
            a = rng.integers(0, native.single_action_space.n, size=n)
        else:  # beyond [-1, 1] too: both clip
            a = rng.uniform(-1.5, 1.5, size=(n, 1)).astype(np.float32)
        out1, out2 = native.step(a), sync.step(a)
        for u, w, what in zip(out1[:4], out2[:4], ("obs", "reward", "term", "trunc"),
                              strict=True):
            assert bits(u) == bits(w), (what, t, u, w)
        assert_same_info(out1[4], out2[4])
        ends += [out1[2].sum(), out1[3].sum()]
        if mode is AutoresetMode.DISABLED and (out1[2] | out1[3]).any():
            mask = out1[2] | out1[3]
            (o1, i1), (o2, i2) = (e.reset(options={"reset_mask": mask}) for e in (native, sync))
            assert bits(o1) == bits(o2)
            assert_same_info(i1, i2)
    return ends


@pytest.mark.slow
@pytest.mark.parametrize("integrator", cartpos.INTEGRATORS)
@pytest.mark.parametrize("reward", REWARDS)
def test_bitwise_parity_with_single_envs(integrator, reward):
    for action_type, observation, mode in itertools.product(
            ("discrete", "continuous"), ("position", "position-velocity"), AutoresetMode):
        ends = run_parity(mode, integrator=integrator, reward=reward, action_type=action_type,
                          observation=observation, max_episode_steps=15)
        assert ends.min() > 0  # both terminations and truncations were crossed


def test_bitwise_parity_with_single_envs_one_cell():
    """One cell of the grid above (marked slow), so the quick loop keeps the parity check."""
    test_bitwise_parity_with_single_envs("paper-code", "sparse")


def test_parity_with_own_horizon_options_and_cart():
    kw = dict(integrator="exact", reward="tent", alpha=-3.0, beta=4.0, dt=0.3, target=5.0,
              x_min=0.0, x_max=6.0, x0=2.0, v0=1.5, voltages=(-2.0, 0.5, 3.0), horizon=9)
    assert run_parity(AutoresetMode.NEXT_STEP, steps=90, **kw).min() > 0
    assert run_parity(AutoresetMode.SAME_STEP, steps=90, seed=3, **kw).min() > 0


@pytest.mark.parametrize("reward", REWARDS)
def test_array_rewards_equal_scalar_rewards(reward):
    from cartpos.rewards import transition_reward

    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-20, 40, 500), [9.9, 10.1, 9.0, 11.0, 5.0, 15.0, 10.0]])
    cols = [rng.normal(size=x.size) for _ in range(4)]
    got = array_reward(reward)(cols[0], cols[1], cols[2], x, cols[3], 10.0, 0.2)
    scalar = transition_reward(reward)
    want = [scalar(a, b, c, d, e, 10.0, 0.2) for a, b, c, d, e in
            zip(cols[0], cols[1], cols[2], x, cols[3], strict=True)]
    assert bits(got) == bits(np.array(want, dtype=np.float64))


def test_make_vec_defaults_and_kwargs():
    envs = gym.make_vec(ID, num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(envs, CartPositionVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.max_episode_steps == 50 and envs.metadata["render_fps"] == 5.0
    longer = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point",
                          max_episode_steps=100, integrator="paper-code", dt=0.1)
    assert longer.max_episode_steps == 100 and longer.metadata["render_fps"] == 10.0
    longer.reset()
    for k in range(100):
        _, _, term, trunc, _ = longer.step(np.full(2, 5))
        assert trunc.all() == (k == 99) and not term.any()
    with pytest.raises(ConfigError, match="num_envs must be >= 1, got 0"):
        CartPositionVectorEnv(num_envs=0)
    with pytest.raises(ConfigError, match="unknown autoreset_mode 'Later'"):
        CartPositionVectorEnv(num_envs=2, autoreset_mode="Later")


def test_vector_reset_options():
    envs = CartPositionVectorEnv(num_envs=3, integrator="paper-code",
                                 observation="position-velocity")
    obs, info = envs.reset(options={"x0": np.array([1.0, 2.0, 3.0]), "v0": -5.0})
    assert obs.tolist() == [[1.0, -5.0], [2.0, -5.0], [3.0, -5.0]]
    assert info["velocity"].tolist() == [-5.0] * 3 and info["_velocity"].all()
    mask = np.array([False, True, False])
    obs, info = envs.reset(options={"reset_mask": mask, "x0": 7.0})
    assert obs[:, 0].tolist() == [1.0, 7.0, 3.0] and info["_step"].tolist() == mask.tolist()
    obs, _ = envs.reset()
    assert obs.tolist() == [[0.0, 0.0]] * 3
    for options, match in [
        ({"speed": 1}, "unknown reset option.s. 'speed'"),
        ({"x0": np.array([1.0, 2.0])}, r"x0 must be a number or an array of shape \(3,\)"),
        ({"x0": np.array([1.0, 2.0, 99.0])}, "x0 must lie on the track"),
        ({"v0": np.array([0.0, 60.0, 0.0])}, r"v0 must lie within \+-50 m/s"),
        ({"reset_mask": np.zeros(3, dtype=bool)}, "reset_mask must be a bool array"),
        ({"reset_mask": np.ones(3)}, "reset_mask must be a bool array"),
    ]:
        with pytest.raises(ConfigError, match=match):
            envs.reset(options=options)
    with pytest.raises(ConfigError, match="seed must be an integer or None"):
        envs.reset(seed=1.5)


def test_vector_bad_actions():
    envs = CartPositionVectorEnv(num_envs=2)
    envs.reset()
    for actions, match in [(np.array([0, 11]), r"not all in \[0, 11\)"),
                           (np.array([0.0, 1.0]), r"must be 2 integers"),
                           (np.array([1, 2, 3]), r"must be 2 integers")]:
        with pytest.raises(ConfigError, match=match):
            envs.step(actions)
    cont = CartPositionVectorEnv(num_envs=2, action_type="continuous")
    cont.reset()
    with pytest.raises(ConfigError, match="must be finite"):
        cont.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(ConfigError, match=r"must be 2 numbers"):
        cont.step(np.zeros((2, 2)))
    disabled = CartPositionVectorEnv(num_envs=2, integrator="paper-code",
                                     autoreset_mode=AutoresetMode.DISABLED)
    disabled.reset()
    disabled.step(np.array([0, 5]))
    _, _, term, _, _ = disabled.step(np.array([0, 5]))
    assert term.tolist() == [True, False]
    with pytest.raises(ConfigError, match=r"sub-environment.s. \[0\] ended"):
        disabled.step(np.array([5, 5]))


def test_vector_render_matches_single():
    kw = dict(integrator="paper-code", render_mode="rgb_array")
    envs = CartPositionVectorEnv(num_envs=2, **kw)
    single = cartpos.CartPositionEnv(**kw)
    envs.reset()
    single.reset()
    envs.step(np.array([9, 5]))
    single.step(9)
    frames = envs.render()
    assert len(frames) == 2 and np.array_equal(frames[0], single.render())
    text = CartPositionVectorEnv(num_envs=2, integrator="paper-code", render_mode="ansi")
    text.reset()
    assert all("x=+0.000 m" in line for line in text.render())

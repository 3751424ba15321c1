"""Start distributions, seeds, the Markov id, dtypes, tight bounds and the checkers (issue 21)."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import cartpos
from cartpos.envs import env as env_module
from cartpos.envs.env import ENV_VEL_ID, REWARD_THRESHOLD, CartPositionEnv
from cartpos.envs.vector_env import CartPositionVectorEnv
from cartpos.envs.wrappers import ScaleObservation, VectorScaleObservation
from cartpos.errors import ConfigError

ID = cartpos.ENV_ID
RANGES = {"x0_range": (-5.0, 15.0), "v0_range": (-3.0, 3.0)}


def starts(env, seeds):
    return [tuple(env.reset(seed=s)[0].tolist()) for s in seeds]


def test_start_draws_reproducible_per_seed_and_in_range():
    env = gym.make(ENV_VEL_ID, dtype="float64", **RANGES)
    a, b = starts(env, [1, 2, 1]), starts(env, [2])
    assert a[0] == a[2] and a[1] == b[0] and a[0] != a[1]
    obs = [env.reset()[0] for _ in range(200)]  # unseeded resets continue the stream
    xs, vs = np.array(obs).T
    assert xs.min() >= -5.0 and xs.max() <= 15.0 and vs.min() >= -3.0 and vs.max() <= 3.0
    assert xs.std() > 4.0 and vs.std() > 1.0  # uniform on [-5, 15]: std 5.8; [-3, 3]: 1.7
    # known answer: Gymnasium's seeding, the position drawn first
    rng, _ = gym.utils.seeding.np_random(1)
    assert a[0] == (rng.uniform(-5.0, 15.0), rng.uniform(-3.0, 3.0))


def test_fixed_start_stays_the_paper_default_and_options_override():
    env = gym.make(ID, integrator="paper-code")
    assert [env.reset(seed=s)[0].tolist() for s in (0, 1)] == [[0.0], [0.0]]
    env = CartPositionEnv(integrator="paper-code", observation="position-velocity", **RANGES)
    obs, _ = env.reset(seed=0, options={"x0": 4.0, "v0": -2.0})
    assert obs.tolist() == [4.0, -2.0]
    obs, _ = env.reset(seed=0, options={"x0_range": (10.0, 10.5)})
    assert 10.0 <= obs[0] <= 10.5 and -3.0 <= obs[1] <= 3.0
    obs, _ = env.reset(options={"v0_range": (1.0, 1.0)})
    assert obs[1] == 1.0 and -5.0 <= obs[0] <= 15.0


def test_vector_sub_envs_draw_independently_and_autoreset_keeps_the_distribution():
    envs = gym.make_vec(ENV_VEL_ID, num_envs=6, vectorization_mode="vector_entry_point",
                        dtype="float64", **RANGES)
    obs, _ = envs.reset(seed=7)
    assert len({tuple(o) for o in obs.tolist()}) == 6  # all different
    first = obs.copy()
    for _ in range(50):  # the spec's time limit ends every episode at step 50
        obs, _, term, trunc, _ = envs.step(np.full(6, 5))
    assert (trunc | term).all()
    obs, rewards, *_ = envs.step(np.full(6, 5))  # NEXT_STEP: the autoreset step
    assert rewards.tolist() == [0.0] * 6
    assert (obs[:, 0] >= -5.0).all() and (obs[:, 0] <= 15.0).all()
    assert (np.abs(obs[:, 1]) <= 3.0).all() and not np.isin(obs, first).any()
    # each sub-environment's second start is what a single env seeded 7 + i draws next
    for i in range(6):
        single = gym.make(ENV_VEL_ID, dtype="float64", **RANGES)
        single.reset(seed=7 + i)
        assert single.reset()[0].tolist() == obs[i].tolist()


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_reset_seed_list_parity_with_single_envs_seeded_one_by_one(mode):
    seeds = [11, 3, 250, 3]
    n, kw = len(seeds), dict(reward="tent", integrator="euler", **RANGES,
                             observation="position-velocity")
    native = gym.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point",
                          autoreset_mode=mode, **kw)
    sync = gym.make_vec(ID, num_envs=n, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **kw)
    singles = [gym.make(ID, **kw) for _ in seeds]
    o1, _ = native.reset(seed=seeds)
    o2, _ = sync.reset(seed=seeds)
    o3 = np.stack([e.reset(seed=s)[0] for e, s in zip(singles, seeds, strict=True)])
    assert o1.tobytes() == o2.tobytes() == o3.tobytes()
    assert o1[1].tolist() == o1[3].tolist() != o1[0].tolist()  # same seed, same start
    rng = np.random.default_rng(np.random.SeedSequence(0))
    ends = 0
    for _ in range(130):
        a = rng.integers(0, 11, size=n)
        out1, out2 = native.step(a), sync.step(a)
        for u, w in zip(out1[:4], out2[:4], strict=True):
            assert np.asarray(u).tobytes() == np.asarray(w).tobytes()
        done = out1[2] | out1[3]
        ends += int(done.sum())
        if mode is AutoresetMode.DISABLED and done.any():
            r1, _ = native.reset(options={"reset_mask": done})
            r2, _ = sync.reset(options={"reset_mask": done})
            assert r1.tobytes() == r2.tobytes()
    assert ends >= n  # autoresets happened, drawing new starts


def test_vector_seed_int_is_seed_plus_index_and_none_entries_keep_streams():
    envs = CartPositionVectorEnv(num_envs=3, observation="position-velocity", **RANGES)
    a, _ = envs.reset(seed=5)
    b, _ = envs.reset(seed=[5, 6, 7])
    assert a.tolist() == b.tolist()
    c, _ = envs.reset(seed=[None, 6, None])
    single = CartPositionEnv(observation="position-velocity", **RANGES)
    single.reset(seed=5)
    assert c[0].tolist() == single.reset()[0].tolist() and c[1].tolist() == b[1].tolist()
    for seed, match in [([1, 2], "a list of 3 non-negative integers"),
                        ([1, 2, -1], "a list of 3"), ([1, 2, 1.5], "a list of 3"),
                        (-1, "seed must be an integer or None"),
                        (True, "seed must be an integer or None")]:
        with pytest.raises(ConfigError, match=match):
            envs.reset(seed=seed)


@pytest.mark.parametrize("options,match", [
    ({"x0": np.array([1.0, 2.0])}, r"x0 must be one number for a single environment"),
    ({"x0": [[1.0]]}, "reset option x0 must be a number"),
    ({"x0": "3"}, "reset option x0 must be a number, got '3'"),
    ({"x0": True}, "reset option x0 must be a number, got True"),
    ({"x0": None}, "reset option x0 must be a number, got None"),
    ({"x0": 1.0, "x0_range": (0, 2)}, "reset options x0 and x0_range exclude each other"),
    ({"x0_range": 3.0}, r"x0_range must be a \(low, high\) pair"),
    ({"x0_range": (3.0, 1.0)}, r"x0_range must be a \(low, high\) pair .* low <= high"),
    ({"x0_range": (1.0, 2.0, 3.0)}, r"x0_range must be a \(low, high\) pair"),
    ({"x0_range": ("a", 1.0)}, r"x0_range must be a \(low, high\) pair"),
    ({"x0_range": (0.0, math.nan)}, r"x0_range must be a \(low, high\) pair"),
    ({"x0_range": (0.0, 25.0)}, r"x0_range must lie on the track \[-10.0, 20.0\] m"),
    ({"v0_range": (-60.0, 0.0)}, r"v0_range must lie within \+-50 m/s"),
    ({"v0": np.inf}, "reset option v0 must be finite"),
    ({"low": 0.0}, r"unknown reset option.s. 'low'; allowed: 'x0', 'v0', 'x0_range'"),
    ({1: 0.0}, r"unknown reset option.s. 1"),
    ("x0=1", "reset options must be a dict"),
])
def test_malformed_reset_options_give_one_line_errors(options, match):
    env = CartPositionEnv(integrator="paper-code")
    with pytest.raises(ConfigError, match=match) as err:
        env.reset(options=options)
    assert "\n" not in str(err.value)
    envs = CartPositionVectorEnv(num_envs=2, integrator="paper-code")
    if "single environment" not in match:
        with pytest.raises(ConfigError, match=match):
            envs.reset(options=options)


@pytest.mark.parametrize("kwargs,match", [
    ({"x0_range": (-20.0, 0.0)}, r"x0_range must lie on the track \[-10.0, 20.0\] m"),
    ({"x0_range": (1.0,)}, r"x0_range must be a \(low, high\) pair"),
    ({"v0_range": "fast"}, r"v0_range must be a \(low, high\) pair"),
    ({"dtype": "float16"}, "dtype must be one of float32, float64, got 'float16'"),
    ({"dtype": int}, "dtype must be one of float32, float64"),
    ({"dtype": "nonsense"}, "dtype must be one of float32, float64, got 'nonsense'"),
])
def test_bad_start_and_dtype_arguments(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        gym.make(ENV_VEL_ID, **kwargs)


def test_markov_id_spec_dtype_and_bounds():
    spec = gym.spec(ENV_VEL_ID)
    assert spec.reward_threshold == REWARD_THRESHOLD == 207.0
    assert spec.max_episode_steps == 50
    env = gym.make(ENV_VEL_ID)
    assert env.observation_space.dtype == np.float32 and env.observation_space.shape == (2,)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32
    obs, *_ = env.step(10)  # V = +5 under euler: x stays 0, v = 10 m/s, visible
    assert obs.tolist() == [0.0, 10.0]
    # the velocity bound is the cart's: euler, alpha = -1, dt = 0.2 -> 2 * 5 / 0.2 = 50 m/s
    np.testing.assert_allclose(env.observation_space.high[1], 50.0, rtol=1e-6)
    assert gym.make(ENV_VEL_ID, dtype=np.float64).observation_space.dtype == np.float64
    assert gym.make(ID).observation_space.dtype == np.float64  # the paper id keeps float64
    envs = gym.make_vec(ENV_VEL_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert envs.reset(seed=0)[0].dtype == np.float32
    assert envs.single_observation_space == env.observation_space


def test_reward_threshold_is_ninety_percent_of_the_proven_optimum():
    from cartpos.control.optimal.best import best_total_reward
    from cartpos.core.dynamics import CartParams

    best = best_total_reward(CartParams(), "euler", "sparse")
    assert best.proven and REWARD_THRESHOLD == pytest.approx(0.9 * best.value)


def test_paper_id_warns_once_that_the_velocity_is_hidden(monkeypatch):
    monkeypatch.setattr(env_module, "_hidden_velocity_warned", False)
    with pytest.warns(UserWarning, match="'position' observation hides the cart's velocity "
                                         "under integrator 'euler'") as record:
        env = gym.make(ID)
    assert [w.filename for w in record] == [__file__]  # the user's line, not Gymnasium's
    obs_plus = (env.reset(seed=0), env.step(10))[1][0]
    obs_minus = (env.reset(seed=0), env.step(0))[1][0]
    assert obs_plus.tolist() == obs_minus.tolist() == [0.0]  # +-10 m/s, not seen
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make(ID)  # once
        gym.make(ENV_VEL_ID)  # Markov
        gym.make(ID, integrator="paper-code")  # alpha = -1: v' = 10 V, Markov in x
        gym.make(ID, integrator="exact")  # once per process, whatever the integrator
        gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert "hides the velocity" in CartPositionEnv.__doc__


def _precision_warnings(record):
    return [str(w.message) for w in record
            if any(k in str(w.message).lower() for k in ("precision", "dtype", "float"))]


CHECKED = [(i, d, g) for i in (ID, ENV_VEL_ID) for d in ("float32", "float64")
           for g in ("euler", "exact", "paper-code")]


@pytest.mark.parametrize("env_id,dtype,integrator", CHECKED)
def test_both_ids_pass_gymnasium_check_env_without_precision_warnings(env_id, dtype,
                                                                       integrator):
    kw = dict(dtype=dtype, integrator=integrator, **RANGES)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        check_env(gym.make(env_id, **kw).unwrapped, skip_render_check=True)
        check_env(ScaleObservation(gym.make(env_id, **kw)), skip_render_check=True)
    assert _precision_warnings(record) == []


@pytest.mark.deep
@pytest.mark.parametrize("env_id,dtype,integrator", CHECKED)
def test_both_ids_pass_sb3_check_env_without_precision_warnings(env_id, dtype, integrator):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    kw = dict(dtype=dtype, integrator=integrator, **RANGES)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        sb3_check_env(gym.make(env_id, **kw), warn=True)
        sb3_check_env(ScaleObservation(gym.make(env_id, **kw)), warn=True)
    assert _precision_warnings(record) == []


def _full_throttle_reach(s, v0: float = 0.0) -> float:
    """Largest speed of full throttle from x_min at ``v0`` until it leaves the track."""
    from cartpos.core.dynamics import advance

    p, best = s.params, abs(v0)
    x, v = p.x_min, v0
    while True:
        x, v = advance(s.code, x, v, s.vmax, p.dt, p.alpha, p.beta, *s.zoh)
        best = max(best, abs(v))
        if x > p.x_max or abs(v) >= s.speed_limit * (1 - 1e-9):
            return best


@pytest.mark.parametrize("integrator", cartpos.INTEGRATORS)
def test_velocity_bound_within_twice_the_reach_and_never_exceeded(integrator):
    rng = np.random.default_rng(np.random.SeedSequence(21))
    carts = [dict(alpha=-0.01), dict(alpha=-0.1), dict(alpha=-1.0), dict(alpha=-0.3, dt=0.05),
             dict(alpha=-0.01, x_min=-1.0, x_max=1.0, target=0.0), dict(beta=100.0)]
    for _ in range(12):
        a = -float(rng.uniform(0.001, 1.9 if integrator == "paper-code" else 5.0))
        top = 1.9 / abs(a) if integrator in ("euler", "semi-implicit") else 2.0
        carts.append(dict(alpha=a, dt=float(rng.uniform(0.01, min(top, 2.0))),
                          x_max=float(rng.uniform(1.0, 200.0)), target=0.5))
    for kw in carts:
        env = CartPositionEnv(integrator=integrator, observation="position-velocity", **kw)
        s = env.settings
        reach = max(_full_throttle_reach(s), _full_throttle_reach(s, s.start_speed_limit))
        assert s.speed_limit <= 2.0 * reach, (kw, s.speed_limit, reach)
        env.action_space.seed(int(rng.integers(1 << 30)))
        for start in (None, {"x0": s.params.x_min}, {"v0": s.start_speed_limit}):
            obs, _ = env.reset(options=start)
            for k in range(400):  # bang-bang from the left end, then random switches
                a = 10 if (start is not None and k < 30) or k % 3 else env.action_space.sample()
                obs, _, term, _, _ = env.step(a)
                assert env.observation_space.contains(obs), (kw, start, k, obs)
                if term:
                    break


def test_track_bound_known_answer():
    # alpha = -0.01, euler: M = 2 * 5 / 0.002 = 5000 m/s, but the 30 m track bounds the speed:
    # u = 10 m/s, c = 0.998, L / dt = 150 m/s; theta = 2 gives the least B:
    # A = (1 + 2c) u = 29.96 m/s, B = c sqrt(A**2 + 2.5 u L / dt) + u = 78.0 m/s
    s = CartPositionEnv(alpha=-0.01, observation="position-velocity").settings
    c, u = 0.998, 10.0
    a = (1 + 2 * c) * u
    assert s.speed_limit == pytest.approx(c * math.sqrt(a * a + 2.5 * u * 150) + u)
    assert s.start_speed_limit == 10.0  # Z = max(|v0|, u)
    with pytest.raises(ConfigError, match=r"v0 must lie within \+-10 m/s"):
        CartPositionEnv(alpha=-0.01).reset(options={"v0": 10.5})
    assert 60.0 < _full_throttle_reach(s) <= s.speed_limit
    # a 2 m track crossed in one step (paper-code: the step moves dt v' = 10 m at 50 m/s):
    # the last speed on the track is at most max(Z, L / dt) = 50 m/s, so B = c 50 + 50
    s = CartPositionEnv(alpha=-0.01, x_min=-1.0, x_max=1.0, target=0.0,
                        integrator="paper-code").settings
    assert s.speed_limit == pytest.approx(0.99 * 50.0 + 50.0)
    assert _full_throttle_reach(s, 50.0) == pytest.approx(s.speed_limit)


def test_scale_observation_wrappers_single_and_vector():
    env = ScaleObservation(gym.make(ENV_VEL_ID))
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.tolist() == pytest.approx([-1 / 3, 0.0])
    obs, *_ = env.step(10)
    assert obs.tolist() == pytest.approx([-1 / 3, 10 * 0.2 / 30])
    assert env.observation_space.contains(obs)
    for mode in AutoresetMode:
        kw = dict(num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode=mode)
        venv, raw = VectorScaleObservation(gym.make_vec(ENV_VEL_ID, **kw)), gym.make_vec(
            ENV_VEL_ID, **kw)
        o, _ = venv.reset(seed=0)
        assert o.shape == (2, 2) and venv.observation_space.contains(o)
        assert o.tolist() == venv.scaler(raw.reset(seed=0)[0]).tolist()
        for _ in range(50):
            o, _, _term, trunc, info = venv.step(np.array([5, 5]))
            u, *_, raw_info = raw.step(np.array([5, 5]))
            assert o.tolist() == venv.scaler(u).tolist()
        assert trunc.all()
        if mode is AutoresetMode.SAME_STEP:
            for i in range(2):
                assert info["final_obs"][i].tolist() == venv.scaler(
                    raw_info["final_obs"][i]).tolist() != raw_info["final_obs"][i].tolist()
    with pytest.raises(ConfigError, match="needs a cartpos environment"):
        ScaleObservation(gym.make("CartPole-v1"))

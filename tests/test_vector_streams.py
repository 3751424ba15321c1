"""The sub-environments' start generators as arrays draw NumPy's bits (issue 29).

Known answers: ``numpy.random.Generator(PCG64(SeedSequence(s))).uniform``, one generator per
seed, against :class:`cartpos.envs.vector_streams.Streams` drawing for all of them at once; and the
vector environment's random starts, resets with masks and options, and autoresets against
single environments seeded one by one.
"""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from cartpos.envs.env import ENV_VEL_ID, CartPositionEnv
from cartpos.envs.vector_env import CartPositionVectorEnv
from cartpos.envs.vector_streams import Streams

SEEDS = [0, 1, 2, 7, 41, 2**31 - 1, 2**32, 2**63 + 11, 2**100 + 5, 123456789]


def test_streams_draw_numpys_pcg64_bits_in_order():
    ranges = [(-10.0, 20.0), (-1.5, 2.5), (0.0, 1e-300)]
    st = Streams(len(SEEDS))
    for i, s in enumerate(SEEDS):
        st.seed(i, s)
    gens = [np.random.Generator(np.random.PCG64(np.random.SeedSequence(s))) for s in SEEDS]
    idx = np.arange(len(SEEDS))
    for sub, rs in ((idx, ranges), (idx[::3], ranges[:1]), (idx[1::2], ranges[1:]), (idx, ranges)):
        got = st.uniform(sub, rs)
        want = np.array([[gens[i].uniform(lo, hi) for lo, hi in rs] for i in sub])
        assert got.tobytes() == want.tobytes()
    for i in idx:  # a snapshot generator continues the stream without advancing it
        a = st.generator(int(i)).random(3)
        assert a.tobytes() == st.generator(int(i)).random(3).tobytes()
        assert a.tobytes() == gens[i].random(3).tobytes()


def test_reseeding_restarts_a_stream_and_unseeded_streams_differ():
    st = Streams(3)
    st.seed(0, 5)
    first = st.uniform(np.array([0]), [(0.0, 1.0)])
    st.seed(0, 5)
    assert st.uniform(np.array([0]), [(0.0, 1.0)]).tobytes() == first.tobytes()
    fresh = st.uniform(np.array([1, 2]), [(0.0, 1.0)])  # fresh OS entropy each
    assert fresh[0, 0] != fresh[1, 0]


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_many_sub_envs_with_random_starts_match_single_envs_seeded_one_by_one(mode):
    n, kw = 40, dict(dtype="float64", x0_range=(-9.0, 19.0), v0_range=(-2.0, 2.0))
    seeds = [3 * i + 1 for i in range(n)]
    native = gym.make_vec(ENV_VEL_ID, num_envs=n, vectorization_mode="vector_entry_point",
                          autoreset_mode=mode, **kw)
    sync = gym.make_vec(ENV_VEL_ID, num_envs=n, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **kw)
    assert native.reset(seed=seeds)[0].tobytes() == sync.reset(seed=seeds)[0].tobytes()
    rng = np.random.default_rng(np.random.SeedSequence(29))
    resets = 0
    for _ in range(120):
        a = rng.integers(0, 11, size=n)
        out1, out2 = native.step(a), sync.step(a)
        for u, w in zip(out1[:4], out2[:4], strict=True):
            assert np.asarray(u).tobytes() == np.asarray(w).tobytes()
        resets += int((out1[2] | out1[3]).sum())
    assert resets > n  # every sub-env autoreset at least once, most more often


def test_masked_resets_with_options_draw_only_for_those_reset():
    n = 5
    envs = CartPositionVectorEnv(num_envs=n, observation="position-velocity")
    envs.reset(seed=100)
    mask = np.array([True, False, True, True, False])
    x0 = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    obs, _ = envs.reset(options={"reset_mask": mask, "x0": x0, "v0_range": (-1.0, 1.0)})
    obs2, _ = envs.reset(options={"x0_range": (0.0, 10.0)})
    for i in range(n):
        single = CartPositionEnv(observation="position-velocity")
        single.reset(seed=100 + i)
        if mask[i]:
            want = single.reset(options={"x0": x0[i], "v0_range": (-1.0, 1.0)})[0]
            assert obs[i].tolist() == want.tolist()
        assert obs2[i].tolist() == single.reset(options={"x0_range": (0.0, 10.0)})[0].tolist()



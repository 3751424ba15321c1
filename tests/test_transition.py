"""The one transition (core.dynamics.transition) and the one state key, in every consumer."""

import math

import numpy as np
import pytest

from cartpos.core import keying
from cartpos.core.dynamics import INTEGRATORS, CartParams, Track, track_of, transition
from cartpos.envs.env import CartPositionEnv
from cartpos.envs.vector_env import CartPositionVectorEnv
from cartpos.learn import qlearning, trajectory
from cartpos.learn.engine import jitted
from cartpos.learn.engine import kernels as K


def test_transition_by_hand():
    p = CartParams()  # alpha -1, beta 10, dt 0.2, track [-10, 20]
    # euler: x' = x + dt v, v' = v + dt (alpha v + beta V)
    assert transition(track_of(p, "euler"), 1.0, 2.0, 5.0) == (1.4, 2.0 + 0.2 * (-2.0 + 50.0),
                                                                False)
    # paper-code: v' = v + (alpha v + beta V) = beta V from rest, x' = x + dt v'
    assert transition(track_of(p, "paper-code"), 0.0, 0.0, 5.0) == (10.0, 50.0, False)
    # the off-track flag is off_track of the new position, both sides of the track
    assert transition(track_of(p, "paper-code"), 19.0, 0.0, 1.0) == (21.0, 10.0, True)
    assert transition(track_of(p, "paper-code"), -9.0, 0.0, -1.0) == (-11.0, -10.0, True)
    assert transition(track_of(p, "paper-code"), 18.0, 0.0, 1.0)[2] is False  # 20.0 is on it


def test_track_record_is_frozen_and_named():
    trk = track_of(CartParams(dt=0.1), "exact")
    assert isinstance(trk, Track) and trk.code == INTEGRATORS.index("exact")
    assert (trk.dt, trk.x_min, trk.x_max) == (0.1, -10.0, 20.0)
    assert (trk.xv, trk.xV, trk.vv, trk.vV) == CartParams(dt=0.1).zoh
    with pytest.raises(AttributeError):
        trk.dt = 0.2


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_compiled_and_array_transitions_are_the_same_bits(integrator):
    trk = track_of(CartParams(), integrator)
    rng = np.random.default_rng(0)
    x = rng.uniform(-12.0, 22.0, 200)
    v = rng.uniform(-30.0, 30.0, 200)
    V = rng.uniform(-5.0, 5.0, 200)
    x1, v1, out = transition(trk, x, v, V)  # the vector env's array form
    assert jitted.transition.py_func.__code__ is transition.__code__
    for j in range(x.size):
        want = transition(trk, float(x[j]), float(v[j]), float(V[j]))
        got = jitted.transition(trk, x[j], v[j], V[j])
        assert (x1[j], v1[j], bool(out[j])) == want == (got[0], got[1], bool(got[2]))
    assert bool(jitted.transition(trk, math.nan, 0.0, 0.0)[2]) is False  # NaN is not off


def test_every_consumer_steps_through_the_one_transition():
    consumers = {
        "reference loop": qlearning.train_reference,
        "kernel checked step": K.checked_step.py_func,
        "rollout": trajectory.rollout,
        "env": CartPositionEnv.step,
        "vector env": CartPositionVectorEnv.step,
    }
    for name, fn in consumers.items():
        names = fn.__code__.co_names
        assert "transition" in names, name
        assert "advance" not in names and "off_track" not in names, name
    # the kernels' training loop and greedy rollout step through the one checked step
    for fn in (K.play_rounds.py_func, K.greedy_rollout.py_func):
        names = fn.__code__.co_names
        assert "checked_step" in names and "transition" not in names, fn.__name__
        assert "advance" not in names and "off_track" not in names, fn.__name__


def test_the_controllers_and_the_reward_trial_step_through_the_one_transition():
    import inspect

    from cartpos.control import lqr
    from cartpos.control.optimal import general, lattice, rest
    from cartpos.rewards import reward_spec

    for module in (lqr, general, lattice, rest, reward_spec):
        code = "\n".join(line for line in inspect.getsource(module).splitlines()
                         if not line.lstrip().startswith(("#", ">>>")))
        assert "transition(" in code, module.__name__
        assert "advance(" not in code and "import advance" not in code, module.__name__


def _np_floor_key(code, use_v, x, v, x_min, width, vwidth):
    """The state key as it was written with numpy.floor (the reference of the bit-identity)."""
    lim = float(keying.KEY_LIMIT)
    f1 = np.floor((x - x_min) / width) if code == 1 else np.floor(x / width + 0.5)
    k1 = int(f1) if abs(f1) < lim else keying.KEY_OVERFLOW
    k2 = 0
    if use_v:
        f2 = np.floor(v / vwidth) if code == 1 else np.floor(v / vwidth + 0.5)
        k2 = int(f2) if abs(f2) < lim else keying.KEY_OVERFLOW
    return k1, k2


def test_bin_keys_by_hand_and_out_of_range():
    assert keying.state_key(1, True, 10.3, -2.5, -10.0, 0.5, 0.25) == (40, -10)  # floor(40.6)
    assert keying.state_key(2, False, -3.5, 0.0, 0.0, 1.0, 1.0)[0] == -3  # halves go up
    assert keying.state_key(2, False, 9.6, 0.0, 0.0, 1.0, 1.0)[0] == 10
    over = keying.KEY_OVERFLOW
    for y in (math.inf, -math.inf, math.nan, 1e300, 2.0**62, -(2.0**62)):
        assert keying.state_key(1, True, y, y, 0.0, 1.0, 1.0) == (over, over), y
        assert tuple(map(int, jitted.state_key(1, True, y, y, 0.0, 1.0, 1.0))) == (over, over)
    just_in = float(np.nextafter(2.0**62, 0.0))
    assert keying.state_key(1, False, just_in, 0.0, 0.0, 1.0, 1.0)[0] == int(just_in)


def test_bin_keys_match_the_numpy_floor_keys_to_the_bit():
    rng = np.random.default_rng(1)
    xs = np.concatenate([rng.uniform(-30.0, 30.0, 300), rng.normal(0.0, 1e17, 100),
                         [0.0, -0.0, 0.5, -0.5, 2.5, -2.5, 1e-300, -1e-300]])
    for code in (1, 2):
        for width in (0.1, 0.5, 1.0, 1e-9):
            for x in xs:
                args = (code, True, float(x), float(-x), -10.0, width, width * 2.0)
                want = _np_floor_key(*args)
                assert tuple(map(int, keying.state_key(*args))) == want, args
                assert tuple(map(int, jitted.state_key(*args))) == want, args

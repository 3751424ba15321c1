"""Compiled rewards and shaping potentials in the single and the vector environment."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import cartpos
from cartpos.core.dynamics import INTEGRATORS
from cartpos.envs.env import CartPositionEnv
from cartpos.errors import ConfigError, RewardError
from cartpos.rewards import register_reward, transition_reward
from cartpos.rewards.potential import potential_function, shaped_reward


def effort(x, v, V, x_next, v_next, r, dt):
    """A user reward of the whole transition (numba compiles it)."""
    return -abs(x_next - r) - 0.05 * (V * V) + (1.0 if abs(v_next) < 5.0 else 0.0)


def far_raises(x_next, r):
    """A position reward that raises off the far side of the track."""
    if x_next > 15.0:
        raise ValueError("too far")
    return -abs(x_next - r)


register_reward("cp_env_effort", effort)
register_reward("cp_env_far_raises", far_raises)

REWARDS = ("sparse", "expr:exp(-(x_next - r)**2) - 0.01*hypot(v_next, V)", "cp_env_effort")
POTENTIALS = (None, "-abs(x - r)", "-(x - r)**2 / 10 + 0.1*tanh(v)")


def _python_score(reward: str, potential: str | None, gamma: float, x_min: float,
                  x_max: float):
    """The reward as the reference engine computes it, in plain Python."""
    base = transition_reward(reward)
    if not potential:
        return base
    phi = potential_function(potential)

    def score(x, v, V, xn, vn, r, dt):
        pn = 0.0 if xn < x_min or xn > x_max else phi(xn, vn, r, dt)
        return shaped_reward(base(x, v, V, xn, vn, r, dt), gamma, phi(x, v, r, dt), pn)

    return score


@pytest.mark.slow
@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("reward", REWARDS)
@pytest.mark.parametrize("potential", POTENTIALS)
def test_single_and_vector_env_rewards_equal_the_python_evaluation(integrator, reward,
                                                                   potential):
    n, steps, gamma = 6, 30, 0.8
    kwargs = {"reward": reward, "integrator": integrator, "potential": potential,
              **({} if potential is None else {"gamma": gamma})}  # gamma is the potential's
    rng = np.random.default_rng(np.random.SeedSequence(11))
    actions = rng.integers(0, 11, size=(steps, n))
    venv = gym.make_vec(cartpos.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode="Disabled", **kwargs)
    venv.reset(seed=0)
    envs = [CartPositionEnv(**kwargs) for _ in range(n)]
    p = envs[0].params
    py = _python_score(reward, potential, gamma, p.x_min, p.x_max)
    for e in envs:
        e.reset(seed=0)
    live = np.ones(n, dtype=bool)
    checked = 0
    for k in range(steps):
        if not live.any():
            break
        _, vrew, vterm, _, _ = venv.step(np.where(live, actions[k], 0))
        for j in np.flatnonzero(live):
            e = envs[j]
            x, v = e._x, e._v
            _, rew, term, _, info = e.step(int(actions[k, j]))
            V = info["voltage"]
            want = py(x, v, V, e._x, e._v, p.target, p.dt)
            assert float.hex(rew) == float.hex(float(want)), (k, j, rew, want)
            assert float.hex(float(vrew[j])) == float.hex(rew), (k, j)
            assert bool(vterm[j]) == term
            checked += 1
            if term:
                live[j] = False
        if not live.all():
            break  # the vector env must be reset by hand (Disabled): stop at the first end
    assert checked >= n


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_shaping_invariant_through_the_env(integrator):
    rng = np.random.default_rng(np.random.SeedSequence(12))
    potential, gamma = "-abs(x - r) + 0.05*v", 0.9
    shaped = CartPositionEnv(reward="quadratic", integrator=integrator, potential=potential,
                             gamma=gamma, horizon=25)
    plain = CartPositionEnv(reward="quadratic", integrator=integrator, horizon=25)
    phi = potential_function(potential)
    p = plain.params
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(40):
        shaped.reset()
        plain.reset()
        phi0 = phi(p.x0, p.v0, p.target, p.dt)
        g, t, done = 1.0, 0, False
        ret_shaped = ret_plain = 0.0
        while not done:
            a = int(rng.integers(0, 11))
            _, rs, term, trunc, _ = shaped.step(a)
            _, rp, term2, trunc2, _ = plain.step(a)
            assert (term, trunc) == (term2, trunc2)
            ret_shaped += g * rs
            ret_plain += g * rp
            g *= gamma
            t += 1
            done = term or trunc
        if term:
            ends["terminated"] += 1
            want = ret_plain - phi0
        else:
            ends["truncated"] += 1
            want = ret_plain + g * phi(plain._x, plain._v, p.target, p.dt) - phi0
        assert math.isclose(ret_shaped, want, rel_tol=1e-12, abs_tol=1e-12)
    assert ends["terminated"] and ends["truncated"]


def test_vector_env_shapes_with_autoreset():
    venv = gym.make_vec(cartpos.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        integrator="paper-code", reward="sparse", potential="-abs(x - r)")
    venv.reset(seed=0)
    _, rew, term, _, _ = venv.step(np.array([10, 0]))  # +5 V: x 0 -> 10; -5 V: 0 -> -10
    assert rew.tolist() == [5.0 + 0.9 * 0.0 + 10.0, 0.0 + 0.9 * -20.0 + 10.0]
    _, rew, term, _, _ = venv.step(np.array([10, 0]))  # +5 V: 10 -> 20; -5 V: -10 -> -20 (off)
    assert term.tolist() == [False, True]
    assert rew.tolist() == [0.0 + 0.9 * -10.0 - 0.0, 0.0 + 0.9 * 0.0 + 20.0]  # Phi(off) = 0
    _, rew, *_ = venv.step(np.array([5, 5]))  # sub-env 1 restarts: reward 0
    assert rew[1] == 0.0


def test_env_arguments_are_checked():
    with pytest.raises(ConfigError, match=r"gamma must lie in \[0, 1\], got 1.5"):
        CartPositionEnv(potential="-x", gamma=1.5)
    with pytest.raises(ConfigError, match=r"bad potential 'V' at column 1"):
        CartPositionEnv(potential="V")
    assert CartPositionEnv(potential="-abs(x-r)").settings.potential == "-abs(x - r)"
    assert CartPositionEnv(potential="").settings.potential is None


def test_compiled_user_reward_still_raises_its_error():
    env = CartPositionEnv(reward="cp_env_far_raises", integrator="paper-code")
    env.reset()
    assert env.step(10)[1] == 0.0  # +5 V: x = 10
    with pytest.raises(RewardError, match="too far"):
        env.step(10)  # x = 20
    venv = gym.make_vec(cartpos.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        integrator="paper-code", reward="cp_env_far_raises")
    venv.reset()
    venv.step(np.array([10, 5]))
    with pytest.raises(RewardError, match="too far"):
        venv.step(np.array([10, 5]))


@pytest.mark.slow
@pytest.mark.parametrize("reward, potential", [  # each pair compiles a kernel (seconds)
    ("5 if r - 0.1 < x_next < r + 0.1 else (1 if r - 1 <= x_next <= r + 1 else 0)", None),
    ("r / 2", "-abs(x - r) if v > 0 else log1p(x*x)"),
    ("x_next", "r * 2"),
    ("clip(x_next, r - 1, r + 1) * (V > 0 or v_next < 0) - sign(v)", "x"),
    ("min(x, x_next, r) ** 3 - max(V, 0) ** 0.5 + atan2(v, 1 + dt)", "-(x - r)**2 / 10"),
])
def test_straight_line_kernel_equals_the_interpreter(reward, potential):
    from cartpos.learn.engine.envscore import shaped_kernel
    from cartpos.rewards import compile_expression
    from cartpos.rewards.potential import potential_program

    rng = np.random.default_rng(np.random.SeedSequence(13))
    n = 300
    x, v, V, xn, vn = (rng.uniform(-12, 22, n) for _ in range(5))
    V[::7] = 0.0
    prog = compile_expression(reward)
    pot = None if potential is None else potential_program(potential)
    out = np.empty(n)
    shaped_kernel(prog, pot)(x, v, V, xn, vn, 10.0, 0.2, 0.9, -10.0, 20.0, out, out)
    py = _python_score("expr:" + reward, potential, 0.9, -10.0, 20.0)
    for j in range(n):
        want = float(py(x[j], v[j], V[j], xn[j], vn[j], 10.0, 0.2))
        assert float.hex(out[j]) == float.hex(want) or (math.isnan(out[j]) and math.isnan(want))

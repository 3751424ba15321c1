"""Non-finite states, rewards and Q-values, and keys out of range: both engines stop alike."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from cartpos.cli.main import main
from cartpos.core.dynamics import CartParams
from cartpos.errors import ConfigError, NonFiniteError
from cartpos.learn.engine import train_batch, train_one
from cartpos.learn.finite_checks import greedy_label
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig
from cartpos.learn.trajectory import rollout
from conftest import SMALL_BUDGET


def errors_of(config: TrainConfig) -> list[str]:
    """The error text of each engine (and of a batch of three runs that holds it)."""
    texts = []
    for train in (train_one, train_reference):
        with pytest.raises(NonFiniteError) as exc:
            train(config)
        texts.append(str(exc.value))
    protocol = {k: getattr(config, k) for k in ("samples", "rounds", "steps", "n_train")}
    batch = [TrainConfig(seed=config.seed + 1, **protocol), config,
             config.replace(seed=config.seed + 2)]
    with pytest.raises(NonFiniteError) as exc:
        train_batch(batch)
    texts.append(str(exc.value))
    return texts


@pytest.mark.parametrize("config, match", [
    (TrainConfig(beta=1e308, integrator="paper-code", **SMALL_BUDGET),  # v_next = beta V: inf
     r"^the cart state is not finite after the step x=0 m, v=0 m/s, V=-?\d V -> x_next=-?inf m,"
     r" v_next=-?inf m/s \(training seed 0, sample 1, round 1, step 1\); the cart parameters"),
    (TrainConfig(reward="expr:x_next if x_next < 14 else 0/0", seed=1, **SMALL_BUDGET),
     r"^reward 'expr:x_next if x_next < 14 else 0 / 0' is nan at .* \(training seed 1, "
     r"sample \d, round \d, step \d+\); a reward must be a finite number$"),
    (TrainConfig(reward="expr:1e308", seed=2, **SMALL_BUDGET),
     r"^the round's total reward reached inf at .* \(training seed 2, sample 1, round 1, step "
     r"2\); the rewards of 'expr:1e\+308' are too large in magnitude$"),
    (TrainConfig(reward="expr:1e307", lr=1.0, gamma=1.0, seed=2,
                 **{**SMALL_BUDGET, "steps": 5, "rounds": 10}),
     r"^the Q-value update is inf at .* \(training seed 2, sample \d, round \d+, step \d\); "
     r"the rewards are too large"),
    (TrainConfig(state="bins:1,1e-300", observation="position-velocity", seed=3, **SMALL_BUDGET),
     r"^the state key of the step .* lies beyond the 64-bit key range \(\+-2\^62\) with state "
     r"keying 'bins:1,1e-300'; use wider bins$"),
])
def test_both_engines_stop_at_the_same_transition(config, match):
    texts = errors_of(config)
    assert texts[0] == texts[1] == texts[2]
    assert "\n" not in texts[0]
    assert re.search(match, texts[0]), texts[0]


def test_non_finite_on_an_eval_cart_reads_as_the_rollout_says():
    c = TrainConfig(reward="R1", seed=5, **SMALL_BUDGET)
    with pytest.raises(NonFiniteError) as exc:
        train_batch([c], eval_carts=[[-1.0, 10.0], [-1.0, 1e308]])
    policy = train_one(c).policy()
    with pytest.raises(NonFiniteError) as ref:
        rollout(policy, c.cart.replace(beta=1e308), c.integrator, c.steps, reward=c.reward,
                label=greedy_label(c.seed, (-1.0, 1e308)))
    assert str(exc.value) == str(ref.value)
    assert "(the greedy rollout of seed 5 on alpha=-1, beta=1e+308, step 1)" in str(exc.value)


def test_rollout_refuses_non_finite_states_and_rewards():
    cart = CartParams()
    with pytest.raises(NonFiniteError, match=r"not finite after the step x=0 m, v=0 m/s, "
                                             r"V=nan V .*\(the rollout, step 1\)"):
        rollout(lambda x, v, k: math.nan, cart, "euler", 5)
    with pytest.raises(NonFiniteError, match=r"reward 'expr:1 / \(x_next - 2\)' is inf .*"
                                             r"\(the rollout, step 1\)"):
        rollout(lambda x, v, k: 1.0, cart, "paper-code", 5, reward="expr:1/(x_next - 2)")
    ro = rollout(lambda x, v, k: 1.0, cart, "paper-code", 3, reward="expr:x_next - x")
    assert np.array_equal(ro.rewards, [2.0, 2.0, 2.0])


@pytest.mark.parametrize("kwargs, match", [
    ({"state": "bins:1e-300"}, r"state keying bins:1e-300 is too narrow: the track \[-10, 20\]"
                               r" m spans 3e\+301 bins, beyond the 64-bit key range \(2\^62\);"
                               r" use a width above 6.51e-18 m"),
    ({"state": "bins:1,1e-300", "observation": "position-velocity", "v0": 1.0},
     r"velocity bins of 1e-300 m/s is too narrow for the start velocity 1 m/s"),
])
def test_bins_whose_keys_overflow_are_refused_before_any_work(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        TrainConfig(**kwargs)
    TrainConfig(state="bins:1e-17")  # just wide enough: accepted


def test_cli_non_finite_is_one_line_exit_2(capsys, tmp_path):
    out = tmp_path / "o"
    code = main(["train", "--samples", "3", "--rounds", "2", "--steps", "10", "--n-train", "50",
                 "--no-progress", "--beta", "1e308", "--seeds", "0:3", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "the cart state is not finite after the step" in err
    assert not out.exists() or not any(out.iterdir())
    code = main(["train", "--samples", "3", "--rounds", "2", "--steps", "10", "--n-train", "50",
                 "--no-progress", "--state", "bins:1e-300", "--json"])
    assert code == 2 and "too narrow" in capsys.readouterr().err

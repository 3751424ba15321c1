import sys
import types

import pytest

from cartpos.errors import UnknownNameError
from cartpos.rewards import get_reward, quadratic, register_reward, reward_code, sparse, tent


def test_quadratic():
    assert quadratic(10.0, 10.0) == 0.0
    assert quadratic(8.0, 10.0) == -4.0
    assert quadratic(-10.0, 10.0) == -400.0


def test_tent_open_interval():
    r = 10.0
    assert tent(10.0, r) == 5.0
    assert tent(12.0, r) == 3.0
    assert tent(13.0, r) == 2.0
    assert tent(17.0, r) == 0.0
    assert tent(5.0, r) == 0.0 and tent(15.0, r) == 0.0  # open ends
    assert tent(5.0000001, r) == pytest.approx(1e-7, abs=1e-12)


def test_paper_r2_cycle_total_86():
    # 12, 13, 17 repeating over the tail, per the paper's R2 figure
    assert tent(12.0, 10.0) + tent(13.0, 10.0) + tent(17.0, 10.0) == 5.0


def test_sparse_boundaries():
    r = 10.0
    assert sparse(10.0, r) == 5.0
    assert sparse(r - 0.1, r) == 1.0  # closed at r - 0.1 (1, not 5)
    assert sparse(r + 0.1, r) == 1.0
    assert sparse(r - 1.0, r) == 1.0 and sparse(r + 1.0, r) == 1.0  # closed at +-1
    assert sparse(9.95, r) == 5.0
    assert sparse(8.999, r) == 0.0 and sparse(11.001, r) == 0.0
    assert sparse(8.0, r) == 0.0


def test_aliases_and_codes():
    assert get_reward("R1") is quadratic and get_reward("r3") is sparse
    assert [reward_code(n) for n in ("quadratic", "tent", "sparse", "R2")] == [0, 1, 2, 1]


def test_user_reward_module_function():
    mod = types.ModuleType("my_rewards_mod")
    mod.neg_abs = lambda x, r: -abs(x - r)
    sys.modules["my_rewards_mod"] = mod
    fn = get_reward("my_rewards_mod:neg_abs")
    assert fn(7.0, 10.0) == -3.0
    assert reward_code("my_rewards_mod:neg_abs") == -1
    register_reward("neg_abs", mod.neg_abs)
    assert get_reward("neg_abs")(12.0, 10.0) == -2.0


@pytest.mark.parametrize("name,match", [
    ("R4", "unknown reward 'R4'"),
    ("nosuchmodule_xyz:f", "cannot import module 'nosuchmodule_xyz'"),
    ("math:nosuchfn", "has no function 'nosuchfn'"),
])
def test_bad_reward_names(name, match):
    with pytest.raises(UnknownNameError, match=match):
        get_reward(name)


def test_cannot_shadow_builtin():
    with pytest.raises(UnknownNameError, match="built in"):
        register_reward("sparse", lambda x, r: 0.0)

"""Rewards: the paper's three, reward expressions, and user functions.

Every caller (the reference Q-learning loop, the compiled engine, rollouts, the environment)
scores a step through :func:`transition_reward`, as a function of the whole transition
``(x, v, V, x_next, v_next, r, dt)`` (:data:`TRANSITION_ARGS`): the position (m) and velocity
(m/s) before the step, the voltage (V) held over it, the position and velocity after it, the
target (m) and the step (s). A config names its reward by a *spec* (:mod:`.spec`):

``quadratic`` / ``R1``, ``tent`` / ``R2``, ``sparse`` / ``R3``
    The paper's rewards of the position after the step (:mod:`.builtin`).
``expr:<expression>``
    A reward expression such as ``expr:-(x_next - r)**2 - 0.1*V**2``, parsed against a
    whitelist and never evaluated by Python (:mod:`.expression`); both engines run the same
    compiled program with the same interpreter (:mod:`.program`), so they agree to the bit.
``module:function``
    A user function ``f(x_next, r)`` or ``f(x, v, V, x_next, v_next, r, dt)``, recognised by
    how many positional arguments it accepts (:mod:`.user`). Importing the module runs its
    code. The compiled engine runs it through numba where numba can compile it.
a registered name
    See :func:`register_reward`.

Any of them may be shaped by a potential ``Phi(x, v)`` (:mod:`.potential`): potential-based
shaping, ``reward + gamma Phi(s') - Phi(s)``, which leaves the optimal policies unchanged.
"""

from cartpos.rewards.builtin import PAPER_NAMES, REWARDS, quadratic, reward_value, sparse, tent
from cartpos.rewards.expression import canonical_expression, compile_expression
from cartpos.rewards.potential import canonical_potential, potential_function, shaped_reward
from cartpos.rewards.program import Program, run_program
from cartpos.rewards.reward_spec import (
    EXPR_PREFIX,
    KINDS,
    canonical_reward,
    get_reward,
    register_reward,
    reward_code,
    reward_kind,
    reward_label,
    reward_program,
    transition_reward,
    trial_call,
    user_function,
)
from cartpos.rewards.transition import (
    TRANSITION_ARGS,
    RewardFn,
    TransitionFn,
    describe_transition,
)

__all__ = [
    "EXPR_PREFIX",
    "KINDS",
    "PAPER_NAMES",
    "REWARDS",
    "TRANSITION_ARGS",
    "Program",
    "RewardFn",
    "TransitionFn",
    "canonical_expression",
    "canonical_potential",
    "canonical_reward",
    "compile_expression",
    "describe_transition",
    "get_reward",
    "potential_function",
    "quadratic",
    "register_reward",
    "reward_code",
    "reward_kind",
    "reward_label",
    "reward_program",
    "reward_value",
    "run_program",
    "shaped_reward",
    "sparse",
    "tent",
    "transition_reward",
    "trial_call",
    "user_function",
]

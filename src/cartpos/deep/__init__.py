"""Deep agents on the Gymnasium environment: stable-baselines3 DQN, PPO, SAC and TD3.

This is the paper's "further areas of exploration": a neural network in place of the
Q-table, so that the agent can act on continuous states (``position`` or
``position-velocity`` observations under the ``euler`` or ``exact`` integrators, where the
tabular agent never sees the same state twice) and, with SAC or TD3, on a continuous voltage
(``Box(-1, 1)`` scaled to ``V = a * vmax``).

The task is exactly the tabular one: the same cart, reward, horizon and start, and the
greedy policy is scored by the same :func:`cartpos.analysis.metrics.rollout_metrics` on a
:func:`cartpos.learn.trajectory.rollout` of the deterministic policy. Training steps ``n_envs``
carts as one native vector env (:mod:`cartpos.envs.vector_env`) behind SB3's ``VecEnv`` API.

Modules
-------
:mod:`~cartpos.deep.config`
    :class:`DeepConfig`, the algorithms and their defaults.
:mod:`~.scaling`, :mod:`~.envs`, :mod:`~.vecenv`
    Observation scaling, the single training env, the SB3 adapter of the vector env (built
    from a config, a vector env or the env's arguments).
:mod:`~cartpos.deep.agent`
    :func:`train_deep`, :class:`DeepResult`, :class:`DeepPolicy`, :func:`random_baseline`.
:mod:`~cartpos.deep.seed_summary`
    Runs over seeds and their summary with bootstrap intervals.
:mod:`cartpos.cli.deep`
    ``cartpos train --agent dqn|ppo|sac|td3`` (in the command layer).

Optional dependency
-------------------
torch and stable-baselines3 come from the ``deep`` extra (``pip install 'cartpos[deep]'``,
which pins the CPU build ``torch==2.13.0``). They are imported inside the functions that
need them, so ``import cartpos`` (and this package) works without them; a call that needs
them raises :class:`~cartpos.errors.CartposError` naming the extra.

Cost (measured on this project's 2-core CPU, one thread)
--------------------------------------------------------
DQN runs about 350-650 environment steps per second (one gradient step per environment
step, batch 64, a 64-64 MLP), SAC about 130-190 and TD3 about 300-400, the lower ends with
the second core busy. DQN's default 20000 steps take 30-60 s, SAC's 10000 steps 55-80 s;
the easy paper-code task (DQN, 5000 steps) 9-10 s.
"""

from cartpos.infra.lazy import lazy_names

_WHERE = {
    **dict.fromkeys(("DeepPolicy", "DeepResult", "build_model", "random_baseline", "train_deep",
                     "train_dqn", "train_ppo", "train_sac"), "cartpos.deep.agent"),
    **dict.fromkeys(("ALGO_DEFAULTS", "ALGOS", "DEFAULT_BUDGETS", "DeepConfig"),
                    "cartpos.deep.config"),
    **dict.fromkeys(("INSTALL_HINT", "deep_available", "require_deep"), "cartpos.deep.extra"),
    **dict.fromkeys(("ObservationScaler", "make_env", "make_vec_env"), "cartpos.deep.make_envs"),
    **dict.fromkeys(("MIN_SEEDS", "result_row", "study_markdown", "summarize_study"),
                    "cartpos.deep.seed_summary"),
}
"""Where each public name lives: imported on first use, so ``cartpos.deep.config`` (the
command line's options) loads no Gymnasium."""


__getattr__, __dir__ = lazy_names(globals(), _WHERE)


__all__ = [
    "ALGOS",
    "ALGO_DEFAULTS",
    "DEFAULT_BUDGETS",
    "INSTALL_HINT",
    "MIN_SEEDS",
    "DeepConfig",
    "DeepPolicy",
    "DeepResult",
    "ObservationScaler",
    "build_model",
    "deep_available",
    "make_env",
    "make_vec_env",
    "random_baseline",
    "require_deep",
    "result_row",
    "study_markdown",
    "summarize_study",
    "train_deep",
    "train_dqn",
    "train_ppo",
    "train_sac",
]

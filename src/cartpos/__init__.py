"""cartpos: reward functions, tabular Q-learning and control for the cart position problem.

Importing the package registers the Gymnasium environment ``cartpos/CartPosition-v0``.

For a notebook: ``cartpos.train`` (one run, either engine), ``cartpos.run_study`` (many runs
into a resumable store, returned as one table), ``cartpos.rollout`` (any policy on the cart) and
``cartpos.stats`` (statistics over seeds, :mod:`cartpos.analysis.stats`). ``train``,
``run_study`` and ``stats`` are imported on first use, so ``import cartpos`` (and
``cartpos --help``) loads no engine, scipy or pandas.
"""

import importlib

from cartpos.core.dynamics import INTEGRATORS, CartParams, step
from cartpos.envs import task_spec as _task_spec
from cartpos.envs.env import ENV_ID, CartPositionEnv, register
from cartpos.errors import CartposError, ConfigError, ParameterError, UnstableStepError
from cartpos.infra.version import __version__
from cartpos.learn.train_config import TrainConfig, voltage_grid
from cartpos.learn.trajectory import rollout
from cartpos.rewards import REWARDS, get_reward

register()


def _best_total_reward(*args, **kwargs):
    """:func:`cartpos.control.optimal.best_total_reward`, imported on first use.

    Handed to the envs' reward threshold (:func:`cartpos.envs.task_spec.set_optimizer`), so
    ``import cartpos`` loads no optimizer and ``envs/`` imports no later layer.
    """
    from cartpos.control.optimal import best_total_reward

    return best_total_reward(*args, **kwargs)


_task_spec.set_optimizer(_best_total_reward)

_LAZY = {"train": ("cartpos.api", "train"), "run_study": ("cartpos.api", "run_study"),
         "stats": ("cartpos.analysis.stats", None)}
"""Names imported on first use: (module, attribute of it), or (module, None) the module itself."""


def __getattr__(name: str):
    """Import :data:`_LAZY` names on first use."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    where, attribute = _LAZY[name]
    module = importlib.import_module(where)
    value = module if attribute is None else getattr(module, attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "ENV_ID",
    "INTEGRATORS",
    "REWARDS",
    "CartParams",
    "CartPositionEnv",
    "CartposError",
    "ConfigError",
    "ParameterError",
    "TrainConfig",
    "UnstableStepError",
    "__version__",
    "get_reward",
    "rollout",
    "run_study",
    "stats",
    "step",
    "train",
    "voltage_grid",
]

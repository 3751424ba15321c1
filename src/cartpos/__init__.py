"""cartpos: reward functions, tabular Q-learning and control for the cart position problem.

Importing the package registers the Gymnasium environment ``cartpos/CartPosition-v0``: at once
if Gymnasium is imported already, else as soon as it is (or any of ``cartpos.envs``), so
``import cartpos`` (and every command that needs no environment) loads no Gymnasium.

For a notebook: ``cartpos.train`` (one run, either engine), ``cartpos.run_study`` (many runs
into a resumable store, returned as one table), ``cartpos.rollout`` (any policy on the cart) and
``cartpos.stats`` (statistics over seeds, :mod:`cartpos.analysis.stats`). ``train``,
``run_study`` and ``stats`` are imported on first use, so ``import cartpos`` (and
``cartpos --help``) loads no engine, scipy or pandas; ``ENV_ID`` and ``CartPositionEnv`` too.
"""

import importlib
import importlib.abc
import sys

from cartpos.core.dynamics import INTEGRATORS, CartParams, step
from cartpos.errors import CartposError, ConfigError, ParameterError, UnstableStepError
from cartpos.infra.lazy import lazy_names
from cartpos.infra.version import __version__
from cartpos.learn.train_config import TrainConfig, voltage_grid
from cartpos.learn.trajectory import rollout
from cartpos.rewards import REWARDS, get_reward


def _best_total_reward(*args, **kwargs):
    """:func:`cartpos.control.optimal.best_total_reward`, imported on first use.

    Handed to the envs' reward threshold (:func:`cartpos.envs.task_spec.set_optimizer`), so
    ``import cartpos`` loads no optimizer and ``envs/`` imports no later layer.
    """
    from cartpos.control.optimal import best_total_reward

    return best_total_reward(*args, **kwargs)


_ENVS = ("gymnasium", "cartpos.envs.task_spec", "cartpos.envs.env", "cartpos.envs.vector_env")
"""Modules whose import (once finished) registers the environments."""


def _loading(name: str) -> bool:
    """Whether module ``name`` is being imported right now (started, not finished)."""
    spec = getattr(sys.modules.get(name), "__spec__", None)
    return bool(getattr(spec, "_initializing", False))


def _register_envs(finished: str = "") -> None:
    """Hand the envs the optimizer and register them, once Gymnasium and they are importable.

    Nothing while one of :data:`_ENVS` other than ``finished`` (the module whose code just
    ran) is still being imported (its import's end calls this again), nor before Gymnasium
    is imported.
    """
    if _OnGymnasium.done or "gymnasium" not in sys.modules or any(
            _loading(m) for m in _ENVS if m != finished):
        return
    _OnGymnasium.done = True
    from cartpos.envs import task_spec
    from cartpos.envs.env import register

    task_spec.set_optimizer(_best_total_reward)
    register()


class _OnGymnasium(importlib.abc.MetaPathFinder):
    """Calls :func:`_register_envs` at the end of the import of each of :data:`_ENVS`."""

    done = False

    def find_spec(self, name, path=None, target=None):
        if name not in _ENVS or _OnGymnasium.done:
            return None
        for finder in sys.meta_path:  # the spec the other finders give
            spec = None if finder is self else getattr(finder, "find_spec", None) and \
                finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        if loader is None or isinstance(loader, type) or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module):
            run(module)
            _register_envs(name)

        loader.exec_module = exec_module  # this import's own loader object
        return spec


sys.meta_path.insert(0, _OnGymnasium())
_register_envs()  # Gymnasium imported before cartpos

_LAZY = {"train": ("cartpos.api", "train"), "run_study": ("cartpos.api", "run_study"),
         "stats": ("cartpos.analysis.stats", None), "ENV_ID": ("cartpos.envs.env", "ENV_ID"),
         "CartPositionEnv": ("cartpos.envs.env", "CartPositionEnv")}
"""Names imported on first use: (module, attribute of it), or (module, None) the module itself."""


__getattr__, __dir__ = lazy_names(globals(), _LAZY)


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

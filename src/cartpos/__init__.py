"""cartpos: reward functions, tabular Q-learning and control for the cart position problem.

Importing the package registers the Gymnasium environment ``cartpos/CartPosition-v0``.
"""

from cartpos.config import TrainConfig, voltage_grid
from cartpos.dynamics import INTEGRATORS, CartParams, step
from cartpos.env import ENV_ID, CartPositionEnv, register
from cartpos.errors import CartposError, ConfigError, ParameterError, UnstableStepError
from cartpos.rewards import REWARDS, get_reward

__version__ = "0.1.0"

register()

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
    "step",
    "voltage_grid",
]

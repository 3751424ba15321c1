"""The compiled training engine: many Q-learning runs per call, identical to the reference.

:func:`train_one` trains one run and returns the same
:class:`~cartpos.learn.qlearning.TrainResult` as
:func:`~cartpos.learn.qlearning.train_reference`, to the bit. :func:`train_batch` trains many
runs (any mix of seeds, rewards, integrators, cart and learning parameters, schedules, keyings
and voltage sets sharing one protocol) in parallel over cores and returns a
:class:`BatchResult`. The kernels live in :mod:`cartpos.learn.engine.kernels` and are cached on disk
by numba, so only the first start of a fresh install compiles them;
:func:`ensure_compiled` loads or compiles them as a stage of its own (call it before showing
a progress bar). Rewards: built-ins, expressions (a program interpreted in the kernel) and
user functions (numba ``cfunc`` objects, :mod:`cartpos.learn.engine.user_cfunc`) all run in the same
kernels.
"""

from cartpos.learn.engine.batch import train_batch, train_one
from cartpos.learn.engine.batch_result import BatchResult
from cartpos.learn.engine.compile import ensure_compiled
from cartpos.learn.engine.user_cfunc import compiled_reward

__all__ = ["BatchResult", "compiled_reward", "ensure_compiled", "train_batch", "train_one"]

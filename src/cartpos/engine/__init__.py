"""The compiled training engine: many Q-learning runs per call, identical to the reference.

:func:`train_fast` trains one run and returns the same
:class:`~cartpos.agents.qlearning.TrainResult` as
:func:`~cartpos.agents.qlearning.train_reference`, to the bit. :func:`train_batch` trains many
runs (any mix of seeds, rewards, integrators, cart and learning parameters, schedules, keyings
and voltage sets sharing one protocol) in parallel over cores and returns a
:class:`BatchResult`. The kernels live in :mod:`cartpos.engine.kernels` and are cached on disk
by numba, so only the first start of a fresh install compiles them.
"""

from cartpos.engine.batch import BatchResult, train_batch, train_fast

__all__ = ["BatchResult", "train_batch", "train_fast"]

"""What a batch of runs returns: :class:`BatchResult`, one row per config, from either engine.

Both engines fill the same :class:`~cartpos.learn.engine.pack.Outputs` arrays and turn them into
a result with :meth:`BatchResult.from_outputs`: the compiled one in
:func:`~cartpos.learn.engine.batch.train_batch`, the reference one in
:func:`~cartpos.learn.engine.reference.reference_batch`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cartpos.errors import ConfigError
from cartpos.learn.train_config import TrainConfig
from cartpos.learn.trajectory import Rollout

if TYPE_CHECKING:
    from cartpos.learn.engine.pack import Outputs


@dataclass
class BatchResult:
    """What :func:`train_batch` returns: per-run arrays, one row per config.

    Attributes
    ----------
    configs : list of TrainConfig
        The runs, in order.
    learning_curves : numpy.ndarray
        ``(runs, samples)`` mean round total per sample.
    round_totals : numpy.ndarray
        ``(runs, samples * rounds)`` total reward of every round.
    round_lengths : numpy.ndarray
        ``(runs, samples * rounds)`` ``int32`` steps of every round.
    kept_samples : tuple of int
        1-based samples whose rounds' trajectories are kept.
    kept_positions, kept_velocities : numpy.ndarray
        ``(runs, len(kept_samples), rounds, steps + 1)`` in m and m/s, NaN after a round ends.
    kept_voltages : numpy.ndarray
        ``(runs, len(kept_samples), rounds, steps)`` in V, NaN after a round ends.
    greedy_positions, greedy_velocities : numpy.ndarray
        ``(runs, steps + 1)``: the validation rollout (epsilon 0, no learning), NaN padded.
    greedy_voltages, greedy_rewards : numpy.ndarray
        ``(runs, steps)``, NaN padded.
    greedy_terminated : numpy.ndarray
        ``(runs,)`` bool: the validation rollout left the bounds.
    eval_positions : numpy.ndarray or None
        ``(runs, n_eval, steps + 1)``: the greedy policy on cart ``eval_carts[j]``.
    eval_voltages : numpy.ndarray or None
        ``(runs, n_eval, steps)``.
    eval_terminated : numpy.ndarray or None
        ``(runs, n_eval)`` bool.
    total_steps : numpy.ndarray
        ``(runs,)`` ``int64`` agent steps of training.
    n_states : numpy.ndarray
        ``(runs,)`` ``int64`` rows of the final Q-table.
    q_tables : list of (numpy.ndarray, numpy.ndarray) or None
        ``(q, keys)`` of every run if ``return_q``.
    elapsed_s : float
        Wall time of the call, in s.
    eval_velocities, eval_rewards : numpy.ndarray or None
        ``(runs, n_eval, steps + 1)`` and ``(runs, n_eval, steps)``, NaN padded.
    """

    configs: list[TrainConfig]
    learning_curves: np.ndarray
    round_totals: np.ndarray
    round_lengths: np.ndarray
    kept_samples: tuple[int, ...]
    kept_positions: np.ndarray
    kept_velocities: np.ndarray
    kept_voltages: np.ndarray
    greedy_positions: np.ndarray
    greedy_velocities: np.ndarray
    greedy_voltages: np.ndarray
    greedy_rewards: np.ndarray
    greedy_terminated: np.ndarray
    eval_positions: np.ndarray | None
    eval_voltages: np.ndarray | None
    eval_terminated: np.ndarray | None
    total_steps: np.ndarray
    n_states: np.ndarray
    q_tables: list[tuple[np.ndarray, np.ndarray]] | None
    elapsed_s: float
    eval_velocities: np.ndarray | None = None
    eval_rewards: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.configs)

    def greedy_rollout(self, i: int) -> Rollout:
        """The validation rollout of run ``i``, trimmed, as a :class:`Rollout`."""
        n = int(np.count_nonzero(~np.isnan(self.greedy_voltages[i])))
        return Rollout(
            positions=self.greedy_positions[i, :n + 1].copy(),
            velocities=self.greedy_velocities[i, :n + 1].copy(),
            voltages=self.greedy_voltages[i, :n].copy(),
            rewards=self.greedy_rewards[i, :n].copy(),
            terminated=bool(self.greedy_terminated[i]),
            dt=self.configs[i].dt,
        )

    def eval_rollout(self, i: int, j: int) -> Rollout:
        """The greedy policy of run ``i`` on eval cart ``j``, trimmed, as a :class:`Rollout`."""
        if self.eval_positions is None:
            raise ConfigError("this batch was trained without eval_carts")
        n = int(np.count_nonzero(~np.isnan(self.eval_voltages[i, j])))
        return Rollout(
            positions=self.eval_positions[i, j, :n + 1].copy(),
            velocities=self.eval_velocities[i, j, :n + 1].copy(),
            voltages=self.eval_voltages[i, j, :n].copy(),
            rewards=self.eval_rewards[i, j, :n].copy(),
            terminated=bool(self.eval_terminated[i, j]),
            dt=self.configs[i].dt,
        )


    @classmethod
    def from_outputs(cls, configs: Sequence[TrainConfig], out: Outputs,
                     kept_samples: tuple[int, ...], has_eval: bool,
                     q_tables: list[tuple[np.ndarray, np.ndarray]] | None,
                     elapsed_s: float) -> BatchResult:
        """The result of filled outputs ``out``: their arrays and each run's learning curve.

        Parameters
        ----------
        configs : sequence of TrainConfig
            The runs, in the order of ``out``'s rows (sharing ``samples`` and ``rounds``).
        out : Outputs
            The filled arrays of every run.
        kept_samples : tuple of int
            1-based samples whose rounds were kept.
        has_eval : bool
            Whether the greedy policies were rolled on eval carts (else the eval fields are
            ``None``).
        q_tables : list of (numpy.ndarray, numpy.ndarray) or None
            ``(q, keys)`` of every run, if kept.
        elapsed_s : float
            Wall time of the batch, in s.
        """
        configs = list(configs)
        samples, rounds = configs[0].samples, configs[0].rounds
        curves = np.empty((len(configs), samples))
        for i in range(len(configs)):  # the reference's own expression, row by row
            curves[i] = out.totals[i].reshape(samples, rounds).mean(axis=1)
        return cls(
            configs=configs,
            learning_curves=curves,
            round_totals=out.totals,
            round_lengths=out.lengths,
            kept_samples=kept_samples,
            kept_positions=out.kpos,
            kept_velocities=out.kvel,
            kept_voltages=out.kvlt,
            greedy_positions=out.gpos,
            greedy_velocities=out.gvel,
            greedy_voltages=out.gvlt,
            greedy_rewards=out.grew,
            greedy_terminated=out.gterm,
            eval_positions=out.epos if has_eval else None,
            eval_voltages=out.evlt if has_eval else None,
            eval_terminated=out.eterm if has_eval else None,
            total_steps=out.tsteps,
            n_states=out.nstates,
            q_tables=q_tables,
            elapsed_s=elapsed_s,
            eval_velocities=out.evel if has_eval else None,
            eval_rewards=out.erew if has_eval else None,
        )

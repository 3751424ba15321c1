"""The paper's protocol as runs: train, summarise as a plain record, save to disk.

Data flows one way: :class:`~cartpos.config.TrainConfig` -> training (reference loop or
compiled engine) -> :class:`~cartpos.agents.qlearning.TrainResult` -> :func:`run_record`
(a JSON-ready dict of config, metrics and learning curve) -> files.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from cartpos.agents.qlearning import TrainResult, train_reference
from cartpos.config import TrainConfig
from cartpos.errors import check_choice
from cartpos.io import output_dir, write_csv, write_json, write_npz
from cartpos.metrics import converged_after, rollout_metrics

ENGINES: tuple[str, ...] = ("reference", "fast")


def train(
    config: TrainConfig,
    engine: str = "reference",
    progress: Callable[[int], None] | None = None,
) -> TrainResult:
    """Train one agent on ``config`` with the chosen engine.

    Parameters
    ----------
    config : TrainConfig
        The run.
    engine : {"reference", "fast"}
        Plain-Python reference loop, or the compiled engine (bit-identical results).
    progress : callable, optional
        Called with the number of samples done (reference engine only).
    """
    check_choice("engine", engine, ENGINES)
    if engine == "fast":
        from cartpos.engine import train_fast

        return train_fast(config)
    return train_reference(config, progress=progress)


def run_record(result: TrainResult, band: float = 1.0) -> dict:
    """Summarise a run as a plain record: config, learning curve, greedy rollout and metrics."""
    cfg = result.config
    greedy = result.greedy
    metrics = rollout_metrics(greedy, cfg.target, band=band)
    return {
        "config": cfg.to_dict(),
        "config_id": cfg.record_id(),
        "learning_curve": result.learning_curve.tolist(),
        "converged_after": converged_after(result.learning_curve),
        "total_steps": int(result.total_steps),
        "n_states": int(result.q.shape[0]),
        "greedy": {
            "positions": greedy.positions.tolist(),
            "velocities": greedy.velocities.tolist(),
            "voltages": greedy.voltages.tolist(),
            "rewards": greedy.rewards.tolist(),
            "metrics": metrics,
        },
    }


def trajectories_frame(result: TrainResult) -> pd.DataFrame:
    """Every round's trajectory in long form: one row per (round, step) that happened."""
    cfg = result.config
    n_rounds, width = result.positions.shape
    rnd, step = np.meshgrid(np.arange(n_rounds), np.arange(width), indexing="ij")
    valid = step <= result.round_lengths[:, None]
    volts = np.concatenate([result.voltages, np.full((n_rounds, 1), np.nan)], axis=1)
    return pd.DataFrame({
        "sample": (rnd[valid] // cfg.rounds + 1).astype(np.int32),
        "round": (rnd[valid] % cfg.rounds + 1).astype(np.int32),
        "step": step[valid].astype(np.int32),
        "position": result.positions[valid],
        "velocity": result.velocities[valid],
        "voltage": volts[valid],
    })


def save_run(result: TrainResult, out: Path, record: dict | None = None) -> list[Path]:
    """Write ``run.json``, ``qtable.npz``, ``trajectories.csv`` and ``rounds.csv`` into ``out``.

    All four appear together or not at all (see :func:`cartpos.io.output_dir`).
    """
    record = run_record(result) if record is None else record
    cfg = result.config
    rounds = pd.DataFrame({
        "sample": np.repeat(np.arange(1, cfg.samples + 1), cfg.rounds).astype(np.int32),
        "round": np.tile(np.arange(1, cfg.rounds + 1), cfg.samples).astype(np.int32),
        "total_reward": result.round_totals,
        "length": result.round_lengths,
    })
    with output_dir(out) as stage:
        write_json(stage / "run.json", record)
        write_npz(stage / "qtable.npz", q=result.q, keys=result.keys,
                  voltages=np.asarray(cfg.voltages))
        write_csv(stage / "trajectories.csv", trajectories_frame(result))
        write_csv(stage / "rounds.csv", rounds)
    return [Path(out) / n for n in ("run.json", "qtable.npz", "trajectories.csv", "rounds.csv")]

"""The paper's protocol as runs: train, summarise as a plain record, save to disk.

Data flows one way: :class:`~cartpos.learn.train_config.TrainConfig` -> training (reference loop or
compiled engine) -> :class:`~cartpos.learn.qlearning.TrainResult` -> :func:`run_record`
(a JSON-ready dict of config, metrics and learning curve) -> files.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cartpos.analysis.metrics import converged_after, rollout_metrics
from cartpos.errors import ConfigError, check_choice
from cartpos.infra.io import output_dir, write_csv, write_csv_chunks, write_json, write_npz
from cartpos.learn.qlearning import TrainResult, train_reference
from cartpos.learn.train_config import TrainConfig

if TYPE_CHECKING:
    import pandas as pd

ENGINES: tuple[str, ...] = ("auto", "compiled", "reference")
"""The one engine vocabulary of every command and function: ``compiled`` (the numba engine),
``reference`` (the plain-Python loop, bit-identical), ``auto`` (compiled unless the reward is a
``module:function`` numba cannot compile)."""

ENGINE_ALIASES: dict[str, str] = {"fast": "compiled"}
"""Older words still accepted (``--engine fast``)."""


def engine_word(engine: str, allowed: tuple[str, ...] = ENGINES) -> str:
    """The canonical name of ``engine`` (an alias mapped), or :class:`UnknownNameError`."""
    return check_choice("engine", ENGINE_ALIASES.get(engine, engine), allowed)


COLD_ONE_RUN_STEPS = 1_000_000
"""The most agent-steps (samples x rounds x steps) one run may have for ``auto`` to train it in
the reference loop while the compiled engine is not cached: the paper's protocol is 150,000 at
most, which the reference loop trains in a second or a few, where a first compile takes tens of
seconds of wall time."""


def resolve_engine(engine: str, config: TrainConfig) -> str:
    """``"compiled"`` or ``"reference"``: the engine that trains ``config``.

    ``auto`` is ``compiled``, except for a ``module:function`` reward numba cannot compile,
    which trains in the reference loop with one line on stderr saying why; asking for
    ``compiled`` with such a reward is refused (:class:`~cartpos.errors.ConfigError`).
    """
    engine = engine_word(engine)
    if engine == "reference":
        return engine
    from cartpos.rewards import reward_kind

    if reward_kind(config.reward) == "function":
        from cartpos.learn.engine.user_cfunc import compiled_reward, fallback_note

        ufn, reason = compiled_reward(config.reward)
        if ufn is None:
            if engine == "compiled":
                raise ConfigError(f"--engine compiled: reward {config.reward!r} cannot run in "
                                  f"the compiled engine (numba: {reason}); use --engine "
                                  "reference")
            fallback_note(config.reward, reason)
            return "reference"
    return "compiled"


def skip_cold_compile(asked: str, engine: str, config: TrainConfig) -> str:
    """``engine``, or ``"reference"`` where a first compile would cost more than the run.

    ``auto`` (``asked``) trains the ONE run ``config`` of at most :data:`COLD_ONE_RUN_STEPS`
    agent-steps in the reference loop when the compiled engine's specialisation it needs is
    not in numba's cache yet, with one line on stderr saying so: the result is the same to the
    bit, in seconds instead of a first compile's tens of seconds. Call it just before training,
    after the checks of the command's other input.
    """
    if engine_word(asked) != "auto" or engine != "compiled" or not _cold(config):
        return engine
    from cartpos.infra.heartbeat import notice

    notice("cartpos: the compiled engine is not in numba's cache yet; this one run goes to "
           "the reference loop (the same result to the bit, without a first compile; "
           "--engine compiled compiles and caches it)")
    return "reference"


def _cold(config: TrainConfig) -> bool:
    """Whether ``config`` is small and its compiled specialisation is not cached."""
    if config.samples * config.rounds * config.steps > COLD_ONE_RUN_STEPS:
        return False
    from cartpos.learn.engine.compile import is_cached, specialisation_of

    return not is_cached(**specialisation_of(config))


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
    engine : {"reference", "compiled", "auto"}
        Plain-Python reference loop, or the compiled engine (bit-identical results); ``auto``
        is :func:`resolve_engine`'s choice. ``"fast"`` is an old name of ``"compiled"``.
    progress : callable, optional
        Called with the number of samples done (reference engine only).
    """
    asked = engine_word(engine)
    engine = asked if asked == "reference" else resolve_engine(asked, config)
    engine = skip_cold_compile(asked, engine, config)
    if engine == "compiled":
        from cartpos.learn.engine import train_one

        return train_one(config)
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


TRAJECTORY_CHUNK_ROUNDS = 2000
"""Rounds per chunk when ``trajectories.csv`` is written (bounds the memory of the frames)."""


def trajectories_frame(result: TrainResult, rounds: slice = slice(None)) -> pd.DataFrame:
    """Every round's trajectory in long form: one row per (round, step) that happened.

    Parameters
    ----------
    result : TrainResult
        The run.
    rounds : slice
        The rounds (0-based, over all samples) to include; all by default.
    """
    import pandas as pd  # only a single run's files need it

    cfg = result.config
    lo, hi, _ = rounds.indices(result.positions.shape[0])
    width = result.positions.shape[1]
    rnd, step = np.meshgrid(np.arange(lo, hi), np.arange(width), indexing="ij")
    valid = step <= result.round_lengths[lo:hi, None]
    volts = np.concatenate([result.voltages[lo:hi], np.full((hi - lo, 1), np.nan)], axis=1)
    return pd.DataFrame({
        "sample": (rnd[valid] // cfg.rounds + 1).astype(np.int32),
        "round": (rnd[valid] % cfg.rounds + 1).astype(np.int32),
        "step": step[valid].astype(np.int32),
        "position": result.positions[lo:hi][valid],
        "velocity": result.velocities[lo:hi][valid],
        "voltage": volts[valid],
    })


def trajectory_chunks(result: TrainResult, chunk: int = TRAJECTORY_CHUNK_ROUNDS):
    """:func:`trajectories_frame` in pieces of ``chunk`` rounds (their CSVs concatenate)."""
    n = result.positions.shape[0]
    for lo in range(0, max(n, 1), chunk):
        yield trajectories_frame(result, slice(lo, min(n, lo + chunk)))


SINGLE_RUN_FILES: tuple[str, ...] = ("run.json", "qtable.npz", "trajectories.csv", "rounds.csv")
"""What :func:`save_run` writes."""


def save_run(result: TrainResult, out: Path, record: dict | None = None) -> list[Path]:
    """Write ``run.json``, ``qtable.npz``, ``trajectories.csv`` and ``rounds.csv`` into ``out``.

    The four replace the folder's previous outputs as one set, or not at all (see
    :func:`cartpos.infra.io.output_dir`); ``trajectories.csv`` is streamed in chunks of rounds, so
    writing it needs little memory beyond the run itself.
    """
    import pandas as pd  # only a single run's files need it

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
        write_csv_chunks(stage / "trajectories.csv", trajectory_chunks(result))
        write_csv(stage / "rounds.csv", rounds)
    return [Path(out) / n for n in SINGLE_RUN_FILES]

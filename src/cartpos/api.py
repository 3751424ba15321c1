"""The functions a notebook calls: ``cartpos.train`` and ``cartpos.run_study``.

They are exposed at the top level with ``cartpos.rollout`` and the ``cartpos.stats`` module
(:mod:`cartpos.analysis.stats`). Each is a thin front over the one place its work is done:
:func:`cartpos.learn.single_run.train` (one run, either engine),
:func:`cartpos.study.runner.run_study` (many runs, resumable, in a store) with
:func:`cartpos.study.export.runs_frame` (the runs as one table). Arguments are checked as the
commands check them.

Examples
--------
>>> import cartpos
>>> result = cartpos.train(reward="quadratic", integrator="paper-code", samples=3, rounds=4)
>>> result.learning_curve.shape
(3,)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

__all__ = ["run_study", "train"]


def train(config=None, *, engine: str = "auto", progress: Callable[[int], None] | None = None,
          **fields):
    """Train one tabular Q-learning agent with the paper's protocol.

    Parameters
    ----------
    config : TrainConfig, optional
        The run (default: the paper's R3 run under ``euler``, seed 0).
    engine : {"auto", "compiled", "reference"}
        ``compiled`` (numba) and ``reference`` (plain Python) give the same result to the bit;
        ``auto`` picks ``compiled`` unless the reward is a function numba cannot compile.
    progress : callable, optional
        Called with the number of samples done (reference engine only).
    **fields
        :class:`~cartpos.learn.train_config.TrainConfig` fields that replace the config's, for
        example ``reward="quadratic", seed=3, samples=10``.

    Returns
    -------
    TrainResult
        Q-table, learning curve (average reward per sample), every round's trajectory and the
        greedy validation rollout (``result.greedy``).
    """
    from cartpos.learn.single_run import train as train_one
    from cartpos.learn.train_config import TrainConfig

    if config is None:
        config = TrainConfig(**fields)
    elif fields:
        config = config.replace(**fields)
    return train_one(config, engine=engine, progress=progress)


def run_study(study, store: Path | str | None = None, *, seeds: str | range | None = None,
              backend=None, chunk_size: int | None = None, progress: bool = False,
              engine: str = "auto"):
    """Train every run of a study that its store lacks, and return all its runs as one table.

    What ``cartpos study run`` then ``cartpos study export`` do: a rerun trains only what is
    missing, and a killed run loses nothing committed.

    Parameters
    ----------
    study : Study, str, path or dict
        A study (:class:`cartpos.study.spec.Study`), a study file, the name of a built-in
        study (``paper``, ``reward-shaping``, ``hyperparameters``) or a study as a dict (the
        TOML file's tables).
    store : path, optional
        The SQLite store (default ``results/<study name>.sqlite``).
    seeds : str or range, optional
        Replaces the study's seeds: ``"A:B"`` (seeds ``A .. B-1``) or a ``range``.
    backend : Backend, optional
        Where chunks train (default this process; :class:`cartpos.study.ray_backend.RayBackend`
        for Ray).
    chunk_size : int, optional
        Runs per chunk (default the study's).
    progress : bool
        Show a progress bar on stderr.
    engine : {"auto", "reference"}
        ``reference`` trains every run in the plain-Python loop (same results, slower).

    Returns
    -------
    pandas.DataFrame
        One row per run: study, arm, stratum, config id, seed, the config's fields and every
        measured metric (:meth:`cartpos.study.results.StudyResults.frame` of the results
        handle the runner returns).
    """
    from cartpos.core.validate import seed_range
    from cartpos.learn.single_run import engine_word
    from cartpos.study.runner import run_study as run_into_store
    from cartpos.study.spec import Study, load_study, study_from_dict

    engine = engine_word(engine, ("auto", "reference"))
    if seeds is not None:  # checked as --seeds is
        text = seeds if isinstance(seeds, str) else f"{seeds.start}:{seeds.stop}"
        seeds = seed_range(text, "seeds")
    if isinstance(study, dict):
        study = study_from_dict(study if seeds is None else
                                {**study, "seeds": f"{seeds.start}:{seeds.stop}"})
    elif not isinstance(study, Study):
        study = load_study(study, seeds=seeds)
    elif seeds is not None:
        study = dataclasses.replace(study, seeds=seeds)
    path = Path(store) if store is not None else study.default_store()
    return run_into_store(study, path, backend=backend, chunk_size=chunk_size,
                          progress=progress, engine=engine).frame()

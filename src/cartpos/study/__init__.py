"""Studies: compare rewards and settings over thousands of runs, from a file, resumable.

:mod:`~cartpos.study.spec` reads a study file (TOML) into cells (configs) and arms,
:mod:`~cartpos.study.store` is the SQLite results store (one row per run),
:mod:`~cartpos.study.measure` turns a trained run into a row,
:mod:`~cartpos.study.runner` plans chunks of missing runs and executes them with a backend,
:mod:`~cartpos.study.ray_backend` is the backend that runs them as Ray tasks (optional extra),
:mod:`~cartpos.study.optimum` the optimum and random-policy references of each cell
(the optimality gap and the normalization; the statistics are :mod:`cartpos.analysis.stats`),
:mod:`~cartpos.study.export` the tidy table of runs; the comparison report of a study is
an output, :mod:`cartpos.report.study_report`.
"""

from cartpos.infra.lazy import lazy_names
from cartpos.study.spec import Cell, Study, StudyError, load_study
from cartpos.study.store import open_reader, open_writer

_LAZY = dict.fromkeys(("Chunk", "LocalBackend", "execute_chunk", "plan_chunks", "run_study"),
                      "cartpos.study.runner")
"""Names of :mod:`~cartpos.study.runner`, imported on first use: the runner loads the compiled
engine (numba, about a second), which the readers of a store (``status``, ``export``) never
need."""

__getattr__, __dir__ = lazy_names(globals(), _LAZY)


__all__ = [
    "Cell",
    "Chunk",
    "LocalBackend",
    "Study",
    "StudyError",
    "execute_chunk",
    "load_study",
    "open_reader",
    "open_writer",
    "plan_chunks",
    "run_study",
]

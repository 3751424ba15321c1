"""A study's stored runs: the one handle every reader reads them through.

:func:`cartpos.study.runner.run_study` returns a :class:`StudyResults` (the study, its store
and what the call trained); :func:`open_results` gives the same handle of a store trained
before. Its readers: :meth:`StudyResults.cells` (per cell, metrics and arrays over seeds),
:meth:`StudyResults.rows` (every run's stored columns, cell by cell, seed by seed,
streamed; :meth:`StudyResults.runs` as a list) and
:meth:`StudyResults.frame` (the tidy table of :mod:`cartpos.study.export`).
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cartpos.learn.train_config import VARIANT_DEFAULTS
from cartpos.study.measure import LIST_METRICS
from cartpos.study.spec import FIELD_TYPES, Cell, Study
from cartpos.study.store import Store, StoreError, open_reader

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class CellRuns:
    """The stored runs of one cell, ordered by seed.

    Attributes
    ----------
    cell : Cell
    seeds : numpy.ndarray
        ``int64`` seeds present in the store (within the study's range).
    metrics : list of dict
        The runs' metrics (:mod:`cartpos.study.measure`), one per seed.
    arrays : dict of str to list of numpy.ndarray
        Requested array columns, one array per seed.
    """

    cell: Cell
    seeds: np.ndarray
    metrics: list[dict]
    arrays: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.seeds.size)

    def values(self, key: str) -> np.ndarray:
        """Metric ``key`` over seeds as floats (``None``/missing as NaN, bools as 0/1)."""
        out = np.full(len(self.metrics), np.nan)
        for i, m in enumerate(self.metrics):
            v = m.get(key)
            if v is not None:
                out[i] = float(v)
        return out

    def stacked(self, name: str) -> np.ndarray:
        """Array column ``name`` stacked over seeds (all rows must have one length)."""
        rows = self.arrays[name]
        if not rows:
            return np.zeros((0, 0))
        return np.stack(rows)


def load_cells(study: Study, store: Store | None,
               arrays: tuple[str, ...] = ()) -> dict[str, CellRuns]:
    """Every cell's stored runs (within the study's seeds), by ``config_id``."""
    out: dict[str, CellRuns] = {}
    wanted = study.seeds  # a range: membership is O(1), never a set of every seed
    for cell in study.cells:
        seeds, metrics = [], []
        arr: dict[str, list[np.ndarray]] = {a: [] for a in arrays}
        if store is not None:
            for row in store.read(cell.config_id, ("metrics", *arrays), seeds=study.seeds):
                if row[0] not in wanted:
                    continue
                seeds.append(row[0])
                metrics.append(row[1])
                for a, v in zip(arrays, row[2:], strict=True):
                    arr[a].append(v)
        out[cell.config_id] = CellRuns(cell, np.asarray(seeds, dtype=np.int64), metrics, arr)
    return out


@dataclass(frozen=True)
class StudyResults:
    """A study's runs in its store: what :func:`~cartpos.study.runner.run_study` returns.

    Every reader of a study's runs goes through it (the store is opened, checked as the
    study's, read and closed within each call).

    Attributes
    ----------
    study : Study
    store : pathlib.Path
        The study's SQLite store.
    total : int
        Runs of the study.
    new : int
        Runs this call trained (0 for :func:`open_results`).
    chunks : int
        Chunks this call trained.
    seconds : float
        Wall time of the call (s).
    warm_up_s : float
        Of it, the engine's load or compile (s).
    """

    study: Study
    store: Path
    total: int = 0
    new: int = 0
    chunks: int = 0
    seconds: float = 0.0
    warm_up_s: float = 0.0

    @contextlib.contextmanager
    def reader(self) -> Iterator[Store | None]:
        """The store opened read-only and checked as the study's (``None``: no runs yet)."""
        store = open_reader(self.store, self.study)
        try:
            yield store
        finally:
            if store is not None:
                store.close()

    def cells(self, arrays: tuple[str, ...] = (), *,
              measured: bool = False) -> dict[str, CellRuns]:
        """Every cell's stored runs (:func:`load_cells`), by ``config_id``.

        ``measured``: refuse a store whose rows an earlier cartpos measured (without the
        task criteria a report judges arms by).

        Raises
        ------
        StoreError
            With ``measured``, for a store of runs without a ``measure`` record.
        """
        with self.reader() as store:
            if measured and store is not None and store.has_runs() \
                    and store.measured() is None:
                raise StoreError(
                    f"store {str(self.store)!r} was measured by an earlier cartpos: its rows "
                    "lack the task criteria the report judges arms by; rerun the study into a "
                    "new --store")
            return load_cells(self.study, store, arrays)

    def rows(self, columns: tuple[str, ...] = ("metrics",),
             seeds: range | None = None) -> Iterator[tuple]:
        """Every stored run as ``(cell, seed, *columns)``, streamed: cell by cell, seed by seed.

        ``columns`` as :meth:`cartpos.study.store.Store.read` takes them (``metrics``,
        ``config`` and the array columns); only the study's seeds, or of them only those in
        ``seeds``. The store stays open while the iterator runs and closes when it ends or is
        closed, so a reader of many runs holds one row at a time.
        """
        wanted = self.study.seeds
        with self.reader() as store:
            if store is None:
                return
            for cell in self.study.cells:
                for row in store.read(cell.config_id, columns,
                                      wanted if seeds is None else seeds):
                    if seeds is None or row[0] in wanted:
                        yield (cell, *row)

    def runs(self, columns: tuple[str, ...] = ("metrics",)) -> list[tuple]:
        """Every stored run as ``(cell, seed, *columns)`` (:meth:`rows`, as a list)."""
        return list(self.rows(columns))

    def frame(self) -> pd.DataFrame:
        """The tidy table of the stored runs (the columns of :mod:`cartpos.study.export`)."""
        import pandas as pd

        cells = self.cells()
        records = []
        keys: set[str] = set()
        for runs in cells.values():
            for m in runs.metrics:
                keys.update(k for k in m if k not in LIST_METRICS)
        metric_cols = sorted(keys)
        config_cols = list(FIELD_TYPES)
        for runs in cells.values():
            cell = runs.cell
            cfg = {**VARIANT_DEFAULTS, **cell.config.to_dict()}  # the record omits defaults
            cfg["voltages"] = ",".join(f"{v:g}" for v in cfg["voltages"])
            base = {"study": self.study.name, "arm": cell.arm, "stratum": cell.stratum,
                    "config_id": cell.config_id}
            for seed, m in zip(runs.seeds.tolist(), runs.metrics, strict=True):
                rec = {**base, "seed": seed,  # a field left out of the record at its default
                       **{c: cfg[c] if c in cfg else getattr(cell.config, c)
                          for c in config_cols}}
                for k in metric_cols:
                    v = m.get(k)
                    rec[k] = (float("nan") if v is None else
                              float(v) if isinstance(v, bool) else v)
                records.append(rec)
        columns = ["study", "arm", "stratum", "config_id", "seed", *config_cols, *metric_cols]
        frame = pd.DataFrame.from_records(records, columns=columns)
        for k in metric_cols:
            frame[k] = frame[k].astype(float)
        return frame


def open_results(study: Study, store: Path | str) -> StudyResults:
    """The handle of a store trained before (nothing trained now: ``new == 0``)."""
    return StudyResults(study, Path(store), total=study.n_runs)


@contextlib.contextmanager
def study_store(store: Path | str | None, name: str) -> Iterator[Path]:
    """``store`` as a path, or (``None``) ``name`` in a temporary folder removed on exit.

    Where a report's study keeps its runs when the caller gives no store.
    """
    if store is not None:
        yield Path(store)
        return
    with tempfile.TemporaryDirectory() as tmp:
        yield Path(tmp) / name

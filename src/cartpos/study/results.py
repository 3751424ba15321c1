"""Reading a study's runs back from its store, per cell, as arrays over seeds."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cartpos.study.spec import Cell, Study
from cartpos.study.store import Store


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

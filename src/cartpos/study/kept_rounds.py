"""Whole rounds of chosen samples of one seed per cell: a stored artifact of a study.

A study's store keeps what a row of every run needs (:mod:`cartpos.study.measure`), not
every round of every sample. A report that draws the rounds of some samples of one shown
seed (the paper's figures 4-6, 8-10, 12-14) asks :func:`keep_rounds` for them: it trains
that seed's run again (the same config and seed: the same run, to the bit), keeps the
rounds of the chosen samples whole and writes them beside the store
(:func:`kept_path`, an NPZ written atomically, read with ``allow_pickle=False``). A later
call with the same cells, seed and samples reads them back without training, so the report
layer itself only reads.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cartpos.infra.io import write_npz
from cartpos.study.results import StudyResults
from cartpos.study.runner import train_configs

KEPT_VERSION = 1
"""Version of the artifact's layout (in its index: another version is trained again)."""

KEPT_ARRAYS: tuple[str, ...] = ("kept_positions", "kept_velocities", "kept_voltages",
                                "learning_curves", "greedy_positions")
"""The arrays kept per cell (the names of :class:`~cartpos.learn.engine.BatchResult`)."""


@dataclass(frozen=True)
class KeptRounds:
    """The whole rounds of some samples of one run (one seed of one cell).

    The arrays have a leading run axis of length 1, as a one-run
    :class:`~cartpos.learn.engine.BatchResult` holds them.

    Attributes
    ----------
    config_id : str
        The cell's store key.
    seed : int
    kept_samples : tuple of int
        1-based samples whose rounds are kept.
    kept_positions, kept_velocities : numpy.ndarray
        ``(1, len(kept_samples), rounds, steps + 1)`` in m and m/s, NaN after a round ends.
    kept_voltages : numpy.ndarray
        ``(1, len(kept_samples), rounds, steps)`` in V, NaN after a round ends.
    learning_curves : numpy.ndarray
        ``(1, samples)``: the run's learning curve (the stored run's, to the bit).
    greedy_positions : numpy.ndarray
        ``(1, steps + 1)`` in m: the run's greedy rollout (the stored run's, to the bit).
    """

    config_id: str
    seed: int
    kept_samples: tuple[int, ...]
    kept_positions: np.ndarray
    kept_velocities: np.ndarray
    kept_voltages: np.ndarray
    learning_curves: np.ndarray
    greedy_positions: np.ndarray

    def key(self) -> dict:
        """What the artifact's index records of it."""
        return {"config_id": self.config_id, "seed": self.seed,
                "kept_samples": list(self.kept_samples)}


def kept_path(store: Path | str) -> Path:
    """The artifact beside the store: ``paper.sqlite`` -> ``paper.kept.npz``."""
    store = Path(store)
    return store.with_name(f"{store.stem}.kept.npz")


def read_kept(store: Path | str) -> dict[str, KeptRounds]:
    """The kept rounds of the artifact beside ``store``, by ``config_id``.

    ``{}`` when there is none, or one this version cannot read (which :func:`keep_rounds`
    then writes again).
    """
    path = kept_path(store)
    try:
        with np.load(path, allow_pickle=False) as data:
            index = json.loads(str(data["index"]))
            if not isinstance(index, dict) or index.get("version") != KEPT_VERSION:
                return {}
            out = {}
            for i, rec in enumerate(index["cells"]):
                out[rec["config_id"]] = KeptRounds(
                    rec["config_id"], int(rec["seed"]), tuple(int(s) for s in rec["kept_samples"]),
                    *(np.array(data[f"{i}.{name}"]) for name in KEPT_ARRAYS))
            return out
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile):
        return {}


def keep_rounds(results: StudyResults, wanted: dict[str, tuple[int, ...]], seed: int,
                engine: str = "compiled") -> dict[str, KeptRounds]:
    """The kept rounds of seed ``seed`` of each cell in ``wanted``: read, or trained and stored.

    Parameters
    ----------
    results : StudyResults
        The study and its store (the artifact sits beside it: :func:`kept_path`).
    wanted : dict of str to tuple of int
        ``config_id -> kept samples`` (1-based, sorted).
    seed : int
        The seed shown.
    engine : {"compiled", "reference"}
        The engine that trains what the artifact lacks (both give the same bits).

    Returns
    -------
    dict of str to KeptRounds
        By ``config_id``, in the order of ``wanted``.
    """
    have = read_kept(results.store)
    cells = {c.config_id: c for c in results.study.cells}
    out: dict[str, KeptRounds] = {}
    changed = False
    for cid, samples in wanted.items():
        k = have.get(cid)
        if k is not None and k.key() == {"config_id": cid, "seed": int(seed),
                                         "kept_samples": list(samples)}:
            out[cid] = k
            continue
        b = train_configs([cells[cid].run_config(seed)], tuple(samples), None, engine)
        out[cid] = KeptRounds(cid, int(seed), tuple(int(s) for s in b.kept_samples),
                              *(np.asarray(getattr(b, name)) for name in KEPT_ARRAYS))
        changed = True
    if changed:
        keep = {**{c: k for c, k in have.items() if c in cells and c not in out}, **out}
        index = {"version": KEPT_VERSION, "cells": [k.key() for k in keep.values()]}
        arrays = {f"{i}.{name}": getattr(k, name)
                  for i, k in enumerate(keep.values()) for name in KEPT_ARRAYS}
        write_npz(kept_path(results.store), index=np.array(json.dumps(index)), **arrays)
    return out

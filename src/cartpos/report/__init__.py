"""``cartpos reproduce``: the paper's whole study over many seeds, and a report of every claim.

Modules: :mod:`~cartpos.report.runs` (train many runs: compiled engine or reference loop),
:mod:`~cartpos.report.study` (what runs, per-seed metrics), :mod:`~cartpos.report.claims`
(the paper's numbers and the 16 claims), :mod:`~cartpos.report.findings` (the dynamics
finding and comparison tables), :mod:`~cartpos.report.figures`,
:mod:`~cartpos.report.markdown`, :mod:`~cartpos.report.html`, :mod:`~cartpos.report.hooks`
(the Baselines and Beyond-the-paper sections) and :mod:`~cartpos.report.build` (writes the folder).

The names below are imported on first use, so that ``cartpos.report.runs`` (which the study
runner uses to train) loads without matplotlib and the rest of the report.
"""

from __future__ import annotations

import importlib

_LAZY = {"OUTPUT_FILES": "cartpos.report.build", "reproduce": "cartpos.report.build",
         "Settings": "cartpos.report.study", "default_seeds": "cartpos.report.study"}

__all__ = ["OUTPUT_FILES", "Settings", "default_seeds", "reproduce"]


def __getattr__(name: str):
    """Import :data:`__all__` names lazily."""
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

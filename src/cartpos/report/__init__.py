"""The outputs: the paper's report (``cartpos reproduce``) and a study's comparison report.

The paper's report: :mod:`~cartpos.report.paper_study` (the paper's study through the study
runner, per-seed metrics), :mod:`~cartpos.report.claims` (the paper's numbers and the 16
claims), :mod:`~cartpos.report.findings` (the dynamics finding and comparison tables),
:mod:`~cartpos.report.figures`, :mod:`~cartpos.report.markdown`, :mod:`~cartpos.report.html`,
:mod:`~cartpos.report.extra_sections` (the Baselines and Beyond-the-paper sections),
:mod:`~cartpos.report.number_format` and :mod:`~cartpos.report.build` (writes the folder).
A study's comparison report (``cartpos study report``): :mod:`~cartpos.report.study_report`
and its figures, :mod:`~cartpos.report.study_plots`.

The names below are imported on first use, so that importing one module of the report does
not load matplotlib and the rest of it.
"""

from __future__ import annotations

from cartpos.infra.lazy import lazy_names

_LAZY = {"OUTPUT_FILES": "cartpos.report.build", "reproduce": "cartpos.report.build",
         "Settings": "cartpos.report.paper_study", "default_seeds": "cartpos.report.paper_study"}

__all__ = ["OUTPUT_FILES", "Settings", "default_seeds", "reproduce"]


__getattr__, __dir__ = lazy_names(globals(), _LAZY)

"""``cartpos reproduce``: the paper's whole study over many seeds, and a report of every claim.

Modules: :mod:`~cartpos.report.runs` (train many runs: compiled engine or reference loop),
:mod:`~cartpos.report.study` (what runs, per-seed metrics), :mod:`~cartpos.report.claims`
(the paper's numbers and the 16 claims), :mod:`~cartpos.report.findings` (the dynamics
finding and comparison tables), :mod:`~cartpos.report.figures`,
:mod:`~cartpos.report.markdown`, :mod:`~cartpos.report.html`, :mod:`~cartpos.report.hooks`
(where other sections plug in) and :mod:`~cartpos.report.build` (writes the folder).
"""

from cartpos.report.build import OUTPUT_FILES, reproduce
from cartpos.report.study import Settings, default_seeds

__all__ = ["OUTPUT_FILES", "Settings", "default_seeds", "reproduce"]

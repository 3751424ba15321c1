"""Defaults of the paper's study, in a module light enough for ``cartpos --help`` to import."""

from __future__ import annotations

STUDY_INTEGRATORS: tuple[str, ...] = ("paper-code", "euler", "exact")
"""Integrators of the default study: the published figures' physics, the text's, the truth."""

DEFAULT_SEEDS_ENGINE = 1000
"""Default number of seeds with the compiled engine (:mod:`cartpos.learn.engine`)."""

DEFAULT_SEEDS_REFERENCE = 20
"""Default number of seeds with the plain-Python reference loop (about 1.5 minutes, 2 cores)."""

"""The statistics constants live in one place: N_BOOT and N_BOOT_PERCENTILE of analysis.stats."""

import inspect
import re
from pathlib import Path

import pytest

from cartpos.analysis import stats
from cartpos.deep.seed_summary import summarize_study
from cartpos.report.beyond import summarize_deep
from cartpos.report.finer import summarize_rows

SRC = Path(__file__).resolve().parent.parent / "src" / "cartpos"

LITERAL = re.compile(r"\bn_boot\s*(?::\s*int\s*)?=\s*\d")
"""``n_boot=2000`` or ``n_boot: int = 2000``: a resample count written as a number."""


def test_the_pattern_finds_a_literal_count():
    assert LITERAL.search("def f(rows, n_boot: int = 2000):")
    assert LITERAL.search("summarize(x, n_boot=500, seed=0)")
    assert not LITERAL.search("summarize(x, n_boot=n_boot, seed=0)")
    assert not LITERAL.search("def f(n_boot: int = N_BOOT_PERCENTILE):")


def test_no_module_but_stats_writes_a_resample_count():
    found = [f"{p.relative_to(SRC)}:{i}" for p in sorted(SRC.rglob("*.py"))
             if p != SRC / "analysis" / "stats.py"
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if LITERAL.search(line)]
    assert found == []


@pytest.mark.parametrize("fn", [summarize_rows, summarize_deep, summarize_study])
def test_the_summaries_default_to_the_percentile_constant(fn):
    assert inspect.signature(fn).parameters["n_boot"].default == stats.N_BOOT_PERCENTILE

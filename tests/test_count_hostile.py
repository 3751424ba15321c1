"""The hostile suite's count script collects the suite: at least the cases the docs quote."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from conftest import load_script

ROOT = Path(__file__).resolve().parent.parent


def documented_count() -> int:
    """The number of hostile cases docs/studies.md quotes."""
    text = (ROOT / "docs" / "studies.md").read_text(encoding="utf-8")
    found = re.search(r"it held (\d[\d,]*) cases", " ".join(text.split()))
    assert found, "docs/studies.md no longer quotes the hostile suite's count"
    return int(found.group(1).replace(",", ""))


@pytest.mark.slow
def test_the_hostile_suite_has_at_least_the_documented_cases():
    mod = load_script("benchmarks/count_hostile.py", "count_hostile")
    files = mod.suite_files()
    assert {f.name for f in files} >= {"test_hostile_study.py", "test_hostile_store.py",
                                       "test_hostile_user.py", "test_hostile_outputs.py",
                                       "test_hostile_signals.py", "test_hostile_stdout.py",
                                       "test_malformed_inputs.py"}
    ids = mod.collect(files)
    assert len(ids) >= documented_count() >= 700 and all("::" in i for i in ids)

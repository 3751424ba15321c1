"""The hostile suite's count script collects the suite and finds at least 300 cases."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest


@pytest.mark.slow
def test_the_hostile_suite_has_at_least_300_cases():
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "count_hostile.py"
    spec = importlib.util.spec_from_file_location("count_hostile", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    files = mod.suite_files()
    assert {f.name for f in files} >= {"test_hostile_study.py", "test_hostile_store.py",
                                       "test_hostile_user.py", "test_malformed_inputs.py"}
    ids = mod.collect(files)
    assert len(ids) >= 300 and all("::" in i for i in ids)

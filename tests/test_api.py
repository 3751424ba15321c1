"""The top-level API a notebook uses, and the example of it in the README and docs/usage.md."""

from __future__ import annotations

import contextlib
import io
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cartpos
from cartpos.errors import ConfigError, UnknownNameError
from cartpos.learn.qlearning import train_reference
from cartpos.learn.train_config import TrainConfig
from conftest import TINY_BUDGET, TINY_STUDY

ROOT = Path(__file__).resolve().parents[1]
MARK = "<!-- example: api (run by tests/test_api.py) -->"


def example(page: Path) -> str:
    """The Python block that follows :data:`MARK` on ``page``."""
    text = page.read_text(encoding="utf-8")
    assert text.count(MARK) == 1, page
    m = re.search(re.escape(MARK) + r"\n```python\n(.*?)```\n", text, re.S)
    assert m, page
    return m.group(1)


def test_import_cartpos_stays_light():
    code = ("import sys, cartpos\n"
            "print(sorted(m for m in ('numba', 'scipy', 'pandas', 'matplotlib', 'torch', "
            "'cartpos.learn.engine', 'cartpos.api', 'cartpos.analysis.stats', 'cartpos.study') "
            "if m in sys.modules))\n"
            "print(callable(cartpos.train), callable(cartpos.run_study), "
            "callable(cartpos.rollout), cartpos.stats.__name__)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert res.stdout.splitlines() == ["[]", "True True True cartpos.analysis.stats"]


def test_public_names():
    for name in ("train", "run_study", "rollout", "stats"):
        assert name in cartpos.__all__ and name in dir(cartpos)
    with pytest.raises(AttributeError, match="has no attribute 'nosuch'"):
        cartpos.nosuch  # noqa: B018


def test_train_takes_a_config_or_its_fields():
    ref = train_reference(TrainConfig(**TINY_BUDGET, reward="quadratic", seed=2))
    for result in (cartpos.train(reward="quadratic", seed=2, **TINY_BUDGET),
                   cartpos.train(TrainConfig(**TINY_BUDGET), reward="quadratic", seed=2),
                   cartpos.train(TrainConfig(**TINY_BUDGET, reward="quadratic", seed=2),
                                 engine="reference")):
        assert result.config == ref.config
        assert np.array_equal(result.q, ref.q)
        assert np.array_equal(result.greedy.positions, ref.greedy.positions)
    with pytest.raises(UnknownNameError, match="unknown engine 'warp'"):
        cartpos.train(engine="warp", **TINY_BUDGET)
    with pytest.raises(ConfigError, match="samples must be >= 1"):
        cartpos.train(samples=0)


def test_run_study_takes_a_dict_name_or_study_and_resumes(tmp_path):
    store = tmp_path / "tiny.sqlite"
    small = {**TINY_STUDY, "seeds": "0:2"}
    runs = cartpos.run_study(small, store)
    assert len(runs) == 8 and set(runs["reward"]) == {"quadratic", "sparse"}
    assert set(runs["integrator"]) == {"paper-code", "euler"}
    assert sorted(set(runs["seed"])) == [0, 1]
    again = cartpos.run_study(TINY_STUDY, store, seeds=range(0, 2))  # nothing new to train
    assert again.equals(runs)
    more = cartpos.run_study(TINY_STUDY, store, seeds="0:3")
    assert len(more) == 12
    with pytest.raises(ConfigError, match="seeds '3:1' is reversed or empty"):
        cartpos.run_study(TINY_STUDY, store, seeds="3:1")
    with pytest.raises(UnknownNameError, match="unknown engine 'compiled'; allowed: 'auto', "
                                               "'reference'"):
        cartpos.run_study(TINY_STUDY, store, engine="compiled")


def test_the_example_is_the_same_on_both_pages():
    assert example(ROOT / "README.md") == example(ROOT / "docs" / "usage.md")


def test_the_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    printed = io.StringIO()
    scope: dict = {}
    with contextlib.redirect_stdout(printed):
        exec(compile(example(ROOT / "README.md"), "README.md", "exec"), scope)
    assert len(scope["runs"]) == 40  # "40 runs"
    assert (tmp_path / "results" / "r1-vs-r3.sqlite").exists()
    assert set(scope["runs"]["arm"]) == {"R1", "R3"}
    lines = printed.getvalue().splitlines()
    assert [line.split()[0] for line in lines[-3:-1]] == ["R1", "R3"]  # the IQM of each arm
    assert scope["ro"].positions.size == 51

"""What the test files share: the tiny budgets, the command-line runner, the store helpers.

The quick loop (its measured time is in DEVELOPERS.md, from benchmarks/bench_quick_loop.py)
leaves out the tests marked ``slow`` (each takes more than a few seconds: whole reproduce
runs, Ray clusters, exhaustive optimum searches, deep agents)::

    pytest -m "not slow" -q

Tests marked ``deep`` need the ``[deep]`` extra (torch, stable-baselines3): without it they
are skipped, with a reason naming the missing package (:func:`pytest_collection_modifyitems`),
so the quick loop is green with or without the extra.

Constants are imported by name where a test needs them at import time (in a
``parametrize`` list): ``from conftest import TINY_ARGS``. Everything else is a fixture.
Other branches may add fixtures here by appending them at the end.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path
from typing import NamedTuple

import pytest

from cartpos.cli.main import main

DEEP_PACKAGES: tuple[str, ...] = ("torch", "stable_baselines3")
"""What a test marked ``deep`` needs: the packages of the ``[deep]`` extra."""


def missing_deep_packages() -> list[str]:
    """The packages of :data:`DEEP_PACKAGES` that cannot be imported here (none is imported)."""
    missing = []
    for name in DEEP_PACKAGES:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):  # a finder refused it, or a broken earlier import
            found = False
        if not found:
            missing.append(name)
    return missing


ROOT = Path(__file__).resolve().parents[1]
"""The checkout's root (its ``docs/`` and ``benchmarks/`` scripts are not in the package)."""


def load_script(rel: str, name: str | None = None, *, cached: bool = False):
    """Import a script of the checkout (``docs/generate.py``, ``benchmarks/x.py``) by its path.

    A fresh module each call (``cached``: the one already loaded under ``name``), registered
    in ``sys.modules`` under ``name`` (default ``cartpos_script_<stem>``) before it runs, as
    its dataclasses need.
    """
    path = ROOT / rel
    name = name or f"cartpos_script_{path.stem}"
    if cached and name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def pytest_collection_modifyitems(config, items):
    """Skip the tests marked ``deep`` when the ``[deep]`` extra is missing, naming what is."""
    missing = missing_deep_packages()
    if not missing:
        return
    skip = pytest.mark.skip(reason=f"needs the [deep] extra: {', '.join(missing)} not installed")
    for item in items:
        if item.get_closest_marker("deep") is not None:
            item.add_marker(skip)

TINY_BUDGET: dict[str, int] = {"samples": 3, "rounds": 4, "steps": 10, "n_train": 100}
"""The tiny training budget every quick test uses: 3 samples x 4 rounds x at most 10 steps."""

SMALL_BUDGET: dict[str, int] = {"samples": 6, "rounds": 5, "steps": 20, "n_train": 400}
"""The small budget of the engine parity tests: long enough that runs leave the start."""

TINY_ARGS: list[str] = ["--samples", "3", "--rounds", "4", "--steps", "10", "--n-train", "100",
                        "--no-progress"]
""":data:`TINY_BUDGET` as ``cartpos train`` options (and no progress bar)."""

TINY_STUDY: dict = {
    "name": "tiny", "seeds": "0:6", "base": {"samples": 3},
    "grid": {"integrator": ["paper-code", "euler"]},
    "arm": [{"name": "R1", "reward": "quadratic"}, {"name": "R3", "reward": "sparse"}],
    "measure": {"eval_carts": [[-1.01, 10.0]]},
}
"""A study of 24 runs (2 arms x 2 integrators x 6 seeds) of 3 samples each."""

TINY_REPRODUCE: list[str] = ["--samples", "4", "--no-progress", "--no-baselines", "--no-beyond",
                             "--no-study-report"]
"""``cartpos reproduce`` on 4 samples, without the optional sections (the last one last)."""


class CliResult(NamedTuple):
    """What one ``cartpos`` command gave: exit code, stdout, stderr."""

    code: int
    out: str
    err: str


def run_main(capsys, *argv: str) -> CliResult:
    """Run ``cartpos ARGV`` in this process; return its exit code, stdout and stderr."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return CliResult(code, out, err)


def run_train(capsys, *argv: str, budget: tuple[str, ...] | list[str] = ()) -> CliResult:
    """Run ``cartpos train *budget *ARGV`` in this process (see :func:`run_main`)."""
    return run_main(capsys, "train", *budget, *argv)


# ---------------------------------------------------------------------- study files and stores
def study_toml(d: dict) -> str:
    """A study dict of the shape of :data:`TINY_STUDY` as a TOML study file."""
    lines = [f'name = "{d["name"]}"', f'seeds = "{d["seeds"]}"']
    if "chunk_size" in d:
        lines.append(f"chunk_size = {d['chunk_size']}")
    lines.append("[base]")
    lines += [f"{k} = {v!r}".replace("'", '"') for k, v in d["base"].items()]
    lines.append("[grid]")
    lines += [f"{k} = {v!r}".replace("'", '"') for k, v in d["grid"].items()]
    for arm in d["arm"]:
        lines.append("[[arm]]")
        lines += [f"{k} = {v!r}".replace("'", '"') for k, v in arm.items()]
    lines += ["[measure]", f"eval_carts = {d['measure']['eval_carts']!r}"]
    return "\n".join(lines) + "\n"


def dump_store(path) -> list:
    """Every row of the study store at ``path``, after its integrity check."""
    from cartpos.study.store import open_reader

    r = open_reader(path)
    try:
        assert r.integrity() == "ok"
        return r.dump()
    finally:
        r.close()


def local_dump(tmp_path, d: dict) -> list:
    """The rows the local backend stores for the study dict ``d`` (to compare a backend with)."""
    from cartpos.study.runner import run_study
    from cartpos.study.spec import study_from_dict

    path = tmp_path / f"{d['name']}-local.sqlite"
    run_study(study_from_dict(d), path, progress=False)
    return dump_store(path)


# --------------------------------------------------- the hostile suites' trained study folder
@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A folder with ``tiny.toml`` (``hostile.TINY_TOML``) and its store (6 runs), per module."""
    from hostile import TINY_TOML

    folder = tmp_path_factory.mktemp("trained")
    (folder / "tiny.toml").write_text(TINY_TOML)
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        assert main(["study", "run", "tiny.toml", "--no-progress", "--engine", "reference"]) == 0
    finally:
        os.chdir(cwd)
    return folder


@pytest.fixture
def work(trained, tmp_path, monkeypatch) -> Path:
    """A fresh copy of the trained folder, as the working folder."""
    dst = tmp_path / "w"
    shutil.copytree(trained, dst)
    monkeypatch.chdir(dst)
    return dst


@pytest.fixture
def folder(tmp_path, monkeypatch) -> Path:
    """``tmp_path`` as the working folder, importable (user modules written there load), no .pyc.

    ``test_hostile_study.py`` overrides it with a plain working folder.
    """
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    return tmp_path

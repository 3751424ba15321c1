"""One default integrator everywhere (euler), and every command's output names it (issue 13)."""

from __future__ import annotations

import argparse
import json
import sys

import pytest

from cartpos.cli.human_text import integrator_label, physics_words
from cartpos.cli.main import build_parser
from cartpos.core.dynamics import DEFAULT_INTEGRATOR, CartParams
from cartpos.deep import DeepConfig
from cartpos.envs.env import CartPositionEnv, EnvSettings
from cartpos.learn.train_config import TrainConfig
from cartpos.learn.trajectory import rollout
from cartpos.study.spec import describe_integrators, study_from_dict
from conftest import TINY_ARGS, run_main

HEAD = "with euler (default), dt 0.2 s"
"""What the human output of train, control, optimal and the deep agents says by default."""

STUDY = ('name = "plain"\nseeds = "0:2"\n[base]\nsamples = 2\nrounds = 2\nsteps = 5\n'
         'n_train = 20\n[[arm]]\nname = "R3"\nreward = "sparse"\n')
"""A study file that names no integrator."""


def run(capsys, *argv: str) -> tuple[str, str]:
    code, out, err = run_main(capsys, *argv)
    assert code == 0, err
    return out, err


def _subparsers(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                yield from ((f"{name} {n}", s) for n, s in _subparsers(sub))


def test_one_default_in_every_config_env_rollout_and_command():
    assert DEFAULT_INTEGRATOR == "euler"
    assert TrainConfig().integrator == DeepConfig().integrator == DEFAULT_INTEGRATOR
    assert EnvSettings().integrator == CartPositionEnv().integrator == DEFAULT_INTEGRATOR
    # rollout's default: one step of +5 V from rest is forward Euler's (x 0, v 10 m/s)
    ro = rollout(lambda x, v, k: 5.0, CartParams(), steps=1)
    assert ro.positions.tolist() == [0.0, 0.0] and ro.velocities.tolist() == [0.0, 10.0]
    with_option = {}
    for name, sub in _subparsers(build_parser()):
        for action in sub._actions:
            if "--integrator" in action.option_strings:
                with_option[name] = action
    assert set(with_option) == {"train", "control", "optimal", "reproduce"}
    reproduce = with_option.pop("reproduce")  # repeatable: the study's three integrators
    assert reproduce.default is None and "(default paper-code, euler, exact)" in reproduce.help
    for name, action in with_option.items():
        assert action.default == DEFAULT_INTEGRATOR, name
        assert "(default euler, the paper's text;" in action.help, name


def test_words():
    assert integrator_label("euler") == "euler (default)"
    assert integrator_label("paper-code") == "paper-code"
    assert physics_words("exact", 0.1) == "with exact, dt 0.1 s"
    assert describe_integrators(["euler"]) == "integrator euler"
    assert describe_integrators(("paper-code", "euler")) == "integrators paper-code, euler"


def test_train_names_the_default_in_every_output(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr("cartpos.learn.single_run._cold", lambda c: False)  # a warm cache
    # the result is on stdout, whatever stderr says first (a cold cache compiles the engine)
    out, _ = run(capsys, "train", *TINY_ARGS, "--seed", "1", "--out", str(tmp_path / "one"))
    assert out.startswith(f"trained R3 (sparse) {HEAD}, seed 1, engine compiled: ")
    saved = json.loads((tmp_path / "one" / "run.json").read_text())
    out, _ = run(capsys, "train", *TINY_ARGS, "--seed", "1", "--json")
    printed = json.loads(out)
    assert printed["integrator"] == printed["config"]["integrator"] == "euler"
    assert printed == saved  # run.json and --json are the same record
    out, _ = run(capsys, "train", *TINY_ARGS, "--seeds", "0:2", "--out", str(tmp_path / "many"))
    assert out.startswith(f"trained R3 (sparse) {HEAD}, seeds 0:2 (2 runs, engine compiled): ")
    summary = json.loads(run(capsys, "train", *TINY_ARGS, "--seeds", "0:2", "--json")[0])
    assert summary["integrator"] == summary["config"]["integrator"] == "euler"
    assert json.loads((tmp_path / "many" / "runs.json").read_text())["integrator"] == "euler"
    lines = run(capsys, "train", *TINY_ARGS, "--seeds", "0:2", "--jsonl")[0].splitlines()
    assert [json.loads(line)["integrator"] for line in lines] == ["euler", "euler"]
    # a named integrator is named, without "(default)"
    out, _ = run(capsys, "train", *TINY_ARGS, "--seed", "1", "--integrator", "paper-code", "--out",
                 str(tmp_path / "pc"))
    assert out.startswith("trained R3 (sparse) with paper-code, dt 0.2 s, seed 1, ")


def test_train_output_is_the_same_with_a_cold_engine_cache(capsys, tmp_path, monkeypatch):
    """On a fresh machine the engine compiles first and says so on stderr: stdout is unchanged."""
    import cartpos.learn.engine as engine

    monkeypatch.setattr("cartpos.learn.single_run._cold", lambda c: False)  # (its own test)
    warm = run(capsys, "train", *TINY_ARGS, "--seed", "1", "--json")[0]
    real = engine.ensure_compiled

    def cold(**kwargs):
        sys.stderr.write("cartpos: compiling the training engine (first use after an install)\n")
        return real(**kwargs)

    monkeypatch.setattr(engine, "ensure_compiled", cold)
    out, err = run(capsys, "train", *TINY_ARGS, "--seed", "1", "--json")
    assert err.startswith("cartpos: compiling") and out == warm
    out, err = run(capsys, "train", *TINY_ARGS, "--seed", "1", "--out", str(tmp_path / "one"))
    assert err.startswith("cartpos: compiling")
    assert out.startswith(f"trained R3 (sparse) {HEAD}, seed 1, engine compiled: ")


def test_control_and_optimal_name_the_default(capsys):
    out, _ = run(capsys, "control")
    assert out.startswith(f"p controller (kp 0.2 V/m) {HEAD}, 50 steps: ")
    assert json.loads(run(capsys, "control", "--json")[0])["integrator"] == "euler"
    out, _ = run(capsys, "optimal", "--steps", "6", "--no-continuous", "--no-timings")
    assert out.startswith(f"optimum of the cart task {HEAD}, horizon 6 steps (1.2 s)\n")
    rec = json.loads(run(capsys, "optimal", "--steps", "6", "--no-continuous", "--no-timings",
                         "--json")[0])
    assert rec["integrator"] == rec["settings"]["integrator"] == "euler"
    out, _ = run(capsys, "control", "--integrator", "exact", "--dt", "0.1")
    assert out.startswith("p controller (kp 0.2 V/m) with exact, dt 0.1 s, 50 steps: ")


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_study_commands_name_the_integrators(capsys, tmp_path):
    path = tmp_path / "plain.toml"
    path.write_text(STUDY)
    assert study_from_dict({"name": "x", "seeds": "0:1"}).integrators == ("euler",)
    store = str(tmp_path / "plain.sqlite")
    out, _ = run(capsys, "study", "status", str(path), "--store", store)
    assert out.startswith("study plain: 0 of 2 runs done, 2 missing (seeds 0..1; integrator "
                          "euler; store ")
    rec = json.loads(run(capsys, "study", "status", str(path), "--store", store, "--json")[0])
    assert rec["integrators"] == ["euler"]
    assert [c["integrator"] for a in rec["arms"] for c in a["cells"]] == ["euler"]
    out, _ = run(capsys, "study", "run", str(path), "--store", store, "--no-progress")
    assert out.startswith("study plain (integrator euler): 2 runs in ")
    report = tmp_path / "report"
    out, _ = run(capsys, "study", "report", str(path), "--store", store, "--out", str(report))
    assert out.startswith("study plain (integrator euler): report of 2 of 2 runs in ")
    rj = json.loads((report / "report.json").read_text())
    assert rj["integrators"] == ["euler"]
    assert rj["per_stratum"][0]["arms"][0]["integrator"] == "euler"
    md = (report / "report.md").read_text()
    assert "(seeds 0..1; integrator euler; no strata)" in md
    assert "| arm | reward | integrator |" in md
    assert "| R3 | `R3 (sparse)` | euler |" in md
    # a study over several integrators names them all, in the order of its cells
    status = run(capsys, "study", "status", "reward-shaping", "--store", store + "-none")[0]
    assert "integrators paper-code, euler; store " in status.splitlines()[0]


@pytest.mark.deep
def test_deep_agent_names_the_default(capsys, tmp_path):
    argv = ["train", "--agent", "dqn", "--timesteps", "100", "--steps", "5"]
    out, _ = run(capsys, *argv, "--out", str(tmp_path / "dqn"))
    assert out.startswith(f"trained dqn on R3 (sparse) {HEAD}, observation position, seed 0 ")
    rec = json.loads(run(capsys, *argv, "--json")[0])
    assert rec["integrator"] == rec["config"]["integrator"] == "euler"
    assert json.loads((tmp_path / "dqn" / "run.json").read_text())["integrator"] == "euler"

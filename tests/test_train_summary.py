"""``cartpos train`` with no output option prints a summary; its times say what they are."""

from __future__ import annotations

import json

import pytest

from cartpos.cli.main import build_parser
from cartpos.cli.train import SEEDS_FILES, SUMMARY_METRICS
from conftest import TINY_ARGS, run_main


@pytest.fixture
def cli(capsys):
    """``cli("train", ...)``: run a command in this process (:func:`conftest.run_main`)."""
    return lambda *argv: run_main(capsys, *argv)


@pytest.fixture
def here(tmp_path, monkeypatch):
    """An empty working folder: a command that writes nothing leaves it empty."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_train_alone_prints_a_summary_and_writes_nothing(cli, here):
    res = cli("train", *TINY_ARGS, "--seed", "2")
    assert res.code == 0, res.err
    rec = json.loads(cli("train", *TINY_ARGS, "--seed", "2", "--json").out)
    lines = res.out.splitlines()
    assert lines[0].startswith("trained R3 (sparse) with euler (default)")
    assert f"{rec['total_steps']:,} steps" in lines[0]
    final = f"{rec['learning_curve'][-1]:.4g}"
    assert lines[1].startswith(f"  final reward (average of sample 3): {final}")
    m = rec["greedy"]["metrics"]
    assert lines[2].startswith(f"  greedy rollout: total reward {m['total_reward']:,.0f}"
                               if float(m["total_reward"]).is_integer() else
                               f"  greedy rollout: total reward {m['total_reward']:.4g}")
    assert "steady state" in lines[2] or "leaves the track" in lines[2]
    assert lines[3].startswith("  time: ") and " s wall (the process" in lines[3]
    assert len(lines) == 4 and "wrote" not in res.out  # nothing was written
    assert list(here.iterdir()) == []


def test_train_alone_with_out_says_what_it_wrote(cli, here):
    res = cli("train", *TINY_ARGS, "--out", "run")
    assert res.code == 0, res.err
    assert res.out.splitlines()[-1] == ("  wrote run/ (run.json, qtable.npz, trajectories.csv, "
                                        "rounds.csv)")
    assert {p.name for p in (here / "run").iterdir()} >= {"run.json", "qtable.npz"}


def test_seeds_alone_print_the_table(cli, here):
    res = cli("train", *TINY_ARGS, "--seeds", "0:5")
    assert res.code == 0, res.err
    lines = res.out.splitlines()
    assert "seeds 0:5 (5 runs, engine compiled)" in lines[0]
    assert lines[1] == "  median [95% interval] over runs:"
    labels = [label for label, _ in SUMMARY_METRICS.values()]
    body = lines[2:2 + len(labels)]
    assert [row.strip().split("  ")[0] for row in body] == labels  # one row per metric
    assert all("[interval needs >= 6 runs]" in row or "undefined" in row for row in body)
    assert "steps per wall second: the command's pace, not the engine's" in lines[-1]
    assert "wrote" not in res.out and list(here.iterdir()) == []


def test_seeds_json_files_list_only_what_was_written(cli, here):
    alone = json.loads(cli("train", *TINY_ARGS, "--seeds", "0:5", "--json").out)
    assert alone["files"] == [] and list(here.iterdir()) == []
    saved = json.loads(cli("train", *TINY_ARGS, "--seeds", "0:5", "--json", "--out", "o").out)
    assert saved["files"] == list(SEEDS_FILES)
    assert all((here / "o" / name).is_file() for name in saved["files"])
    assert json.loads((here / "o" / "runs.json").read_text())["files"] == list(SEEDS_FILES)
    for rec in (alone, saved):
        assert "steps_per_s" not in rec and "elapsed_s" not in rec  # the old, unexplained names
        assert 0 < rec["train_s"] <= rec["wall_s"]
        assert rec["steps_per_wall_s"] == pytest.approx(rec["total_steps"] / rec["wall_s"])


def test_train_help_says_the_default_prints():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = " ".join(sub.choices["train"].format_help().split())
    assert "With no output option the command prints a summary on stdout" in text
    assert "train_s, wall_s, steps_per_wall_s" in text
    assert "nothing to do" not in text

"""The forensics search: its declaration, its marks, and the generated page from a tiny run."""

from __future__ import annotations

import importlib.util
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cartpos.report import forensics as F
from cartpos.study.spec import load_study, study_from_dict
from test_docs import table_problems

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_study_is_the_declaration():
    shipped = (ROOT / "src/cartpos/study/studies/forensics.toml").read_text(encoding="utf-8")
    assert shipped == F.study_toml()
    spec = load_study("forensics")
    singles = sum(len(a) for a in F.DIMENSIONS.values())
    sizes = [len(a) for a in F.DIMENSIONS.values()]
    pairs = (sum(sizes) ** 2 - sum(n * n for n in sizes)) // 2
    assert len(F.declared_variants()) == 1 + singles + pairs == 181
    # R1-R3 for every variant under paper-code, and the text and singles under euler, but an
    # arm with the config of an earlier one runs once (R2's dt is 0.1 s already)
    aliases = F.same_config_aliases()
    assert len(spec.cells) == 3 * (1 + singles + pairs) + 3 * (1 + singles) - len(aliases)
    assert aliases[("R2", "paper-code", "dt 0.1 s for every reward")] == F.TEXT
    assert {r for r, _, _ in aliases} == {"R2"} and len(aliases) == 2 + singles - 1
    assert len(spec.seeds) >= 200
    for cell in spec.cells:
        run, integ, label = F.parse_arm(cell.name)
        dt = 0.1 if "dt 0.1 s for every reward" in label else F.RUNS[run]["dt"]
        assert cell.config.dt == dt and cell.config.integrator == integ
        assert cell.exit_within == F.RUNS[run]["exit_within"]


def test_pairs_never_combine_two_alternatives_of_one_detail():
    dim_of = {label: dim for dim, alts in F.DIMENSIONS.items() for label, _ in alts}
    for v in F.declared_variants():
        dims = [dim_of[part] for part in v.label.split(" + ")] if v.fields else []
        assert len(dims) == len(set(dims)) == v.size


def test_the_searched_hypotheses_are_declared():
    cfg = {(r, v.label): v.config(r, "paper-code") for r, _, v in F.searched_arms()}
    assert cfg[("R3", "actions -5 .. 4 V, as range(-5, 5) gives")].voltages == tuple(
        float(x) for x in range(-5, 5))
    assert cfg[("R1", "state with the velocity")].observation == "position-velocity"
    swapped = cfg[("R1", "lr and gamma swapped")]
    assert (swapped.lr, swapped.gamma) == (0.9, 0.05)
    assert cfg[("R1", "dt 0.1 s for every reward")].dt == 0.1
    unexpressed = dict(F.not_searched())
    assert "`first`, `last`, `random`" in unexpressed["argmax and max over the tried actions only"]
    assert "`position`, `position-velocity`" in unexpressed["the state (step, x)"]


def test_variants_with_identical_stored_runs_are_merged():
    from types import SimpleNamespace

    from cartpos.study.results import CellRuns

    def runs(cell, shift):
        arrays = {a: [np.arange(4.0) + shift, np.arange(4.0)] for a in F.FINGERPRINT_ARRAYS}
        return CellRuns(cell, np.array([0, 1]), [{"final_reward": 1.0}] * 2, arrays)

    labels = {F.TEXT: 0.0, "ties last": 0.0, "no 0 V action": 1.0}  # ties last: the same runs
    cells, stored = [], {}
    for label, shift in labels.items():
        for run in F.RUNS:
            cell = SimpleNamespace(name=f"{run} | paper-code | {label}", config_id=f"{run}{label}")
            cells.append(cell)
            stored[cell.config_id] = runs(cell, shift)
    groups = F.distinct_variants(SimpleNamespace(cells=cells), stored)
    assert sorted(sp for _, sp in groups) == [(F.TEXT, "ties last"), ("no 0 V action",)]
    # one array entry apart in one run of one seed: no longer the same runs
    stored["R3ties last"].arrays["greedy_voltages"][1] = np.array([0.0, 1.0, 2.0, 4.0])
    groups = F.distinct_variants(SimpleNamespace(cells=cells), stored)
    assert len(groups) == 3 and all(len(sp) == 1 for _, sp in groups)


def test_zero_of_200_is_bounded_not_zero():
    s = F.score(F.MARKS[0], {"total_reward": np.zeros(200)}, [], "v", "paper-code")
    assert s.k == 0 and s.n == 200
    text = F.share_text(s)
    assert text.startswith("0% (at most ") and "[0%, 0%]" not in text
    bound = float(text.removeprefix("0% (at most ").removesuffix("%)"))
    assert 1.7 <= bound <= 1.9  # Clopper-Pearson: 1 - 0.025 ** (1 / 200) = 1.83%
    one = F.score(F.MARKS[0], {"total_reward": np.r_[-468.0, np.zeros(199)]}, [], "v", "x")
    assert F.share_text(one).startswith("0.5% [")  # not "0%"


def test_first_step_mark_from_the_dynamics():
    assert F.first_voltage("R3") == 4.0  # 4 V gives 40 m/s under paper-code at dt 0.2 s
    mark = next(m for m in F.MARKS if m.key == "R3-first")
    p = {"greedy_voltages": [np.array([4.0, 1.0]), np.array([5.0, 0.0]), np.array([4.0])],
         "v1": np.array([40.0, 50.0, 38.0])}
    assert mark.holds(p, [{}, {}, {}]).tolist() == [True, False, False]
    cv = next(m for m in F.MARKS if m.key == "R1-cycle-V")
    p = {"greedy_voltages": [np.array([5.0, 5.0, -1.0, 1.0, -1.0]), np.array([5.0, 0.0])],
         "has_steady": np.array([1.0, 0.0]), "steady_start": np.array([2.0, 50.0])}
    m = [{"steady_positions": [8.0, 10.0]}, {"steady_positions": None}]
    assert cv.holds(p, m).tolist() == [True, False]
    assert cv.quantity(p, m).tolist() == [0.0, np.inf]


def test_set_distance_and_marks_on_known_values():
    assert F._set_distance([8.0, 10.0], (8.0, 10.0)) == 0.0
    assert F._set_distance([10.0], (8.0, 10.0)) == 2.0
    assert F._set_distance(None, (8.0,)) == np.inf
    cyc = next(m for m in F.MARKS if m.key == "R1-cycle")
    per_seed = {"steady_start": np.array([5.0, 5.0, 4.0]), "has_steady": np.ones(3)}
    metrics = [{"steady_positions": [10.0, 8.0]}, {"steady_positions": [10.0]},
               {"steady_positions": [8.0, 10.0]}]
    assert cyc.holds(per_seed, metrics).tolist() == [True, False, False]
    s = F.score(cyc, per_seed, metrics, "v", "paper-code")
    assert s.share == pytest.approx(1 / 3) and s.median == 0.0 and s.distance == 0.0
    total = next(m for m in F.MARKS if m.key == "R1-total")
    p = {"total_reward": np.array([-468.0, -490.0, -100.0, -495.0])}
    assert total.holds(p, []).tolist() == [True, True, False, False]  # 5%: 23.4 of -468
    assert F.score(total, p, [], "v", "x").distance == pytest.approx(11.0)  # median -479


def _generator():
    spec = importlib.util.spec_from_file_location("docs_generate", ROOT / "docs" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_page_and_claim_lines_from_a_tiny_run(tmp_path):
    from cartpos.study.runner import run_study

    data = tomllib.loads(F.study_toml())
    keep = {F.TEXT, "ties last", "no 0 V action", "state rounded to 1 m"}
    data["arm"] = [a for a in data["arm"] if F.parse_arm(a["name"])[2] in keep]
    data["base"]["samples"] = 4
    data["seeds"] = "0:3"
    spec = study_from_dict(data, "tiny-forensics")
    store = tmp_path / "f.sqlite"
    run_study(spec, store, progress=False)
    gen = _generator()
    text, lines = gen.forensics_page(store, spec, commit="abc1234")
    assert text.startswith("# Forensics")
    assert "(72 runs: 24 cells of seeds 0-2, commit `abc1234`)" in text
    for mark in F.MARKS:
        assert f"### {mark.text}" in text
    assert "## Conclusion" in text and table_problems(text) == []
    assert "[0%, 0%]" not in text and "R3: first step at 4 V, to 40 m/s" in text
    # under paper-code every position is a whole metre: rounding to 1 m is the text again
    spellings = f"{F.TEXT} = state rounded to 1 m"
    assert f"| {spellings} (`paper-code`) |" in text
    assert "state rounded to 1 m (`paper-code`)" not in text.replace(spellings, "")
    assert "| state rounded to 1 m (`euler`) |" in text or \
        "state rounded to 1 m (`euler`)" in text  # under euler positions are not whole metres
    assert "Of the 3 alternatives and pairs run under `paper-code` here, 2 are distinct; 1 " \
        "of them train" in text
    assert "**None of these 2 distinct alternatives and pairs** (of 3 declared" in text
    assert sorted(lines) == sorted(F.CLAIM_MARKS)
    assert all("commit `abc1234`" in line and "seeds 0-2" in line for line in lines.values())
    assert "the text's own reading under `paper-code` already reproduces it" in lines[5]
    assert "; without the published step, at r, from any step on 100% of the seeds of " \
        in lines[10]
    claims = "## The claims\n\n#### 3. R1 something\n\ndetail\n\n#### 4. R1 more\n\nx\n" \
             "## Definitions\n"
    out = gen.add_claim_lines(claims, {3: "LINE3", 4: "LINE4"})
    assert out.splitlines() == ["## The claims", "", "#### 3. R1 something", "", "detail", "",
                               "LINE3", "", "#### 4. R1 more", "", "x", "", "LINE4", "",
                               "## Definitions"]

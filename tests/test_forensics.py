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
    assert len(F.declared_variants()) == 1 + singles + pairs == 112
    # R1-R3 for every variant under paper-code, and the text and singles under euler
    assert len(spec.cells) == 3 * (1 + singles + pairs) + 3 * (1 + singles)
    assert len(spec.seeds) >= 200
    for cell in spec.cells:
        run, integ, _ = F.parse_arm(cell.name)
        assert cell.config.dt == F.RUNS[run]["dt"] and cell.config.integrator == integ
        assert cell.exit_within == F.RUNS[run]["exit_within"]


def test_pairs_never_combine_two_alternatives_of_one_detail():
    for v in F.declared_variants():
        keys = [k for k, _ in v.fields if k != "n_train"]
        assert len(keys) == len(set(keys)) == v.size or (v.size == 0 and not keys)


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
    keep = {F.TEXT, "ties last", "no 0 V action"}
    data["arm"] = [a for a in data["arm"] if F.parse_arm(a["name"])[2] in keep]
    data["base"]["samples"] = 4
    data["seeds"] = "0:3"
    spec = study_from_dict(data, "tiny-forensics")
    store = tmp_path / "f.sqlite"
    run_study(spec, store, progress=False)
    gen = _generator()
    text, lines = gen.forensics_page(store, spec, commit="abc1234")
    assert text.startswith("# Forensics")
    assert "(54 runs: 18 cells of seeds 0-2, commit `abc1234`)" in text
    for mark in F.MARKS:
        assert f"### {mark.text}" in text
    assert "## Conclusion" in text and table_problems(text) == []
    assert sorted(lines) == sorted(F.CLAIM_MARKS)
    claims = "## The claims\n\n#### 3. R1 something\n\ndetail\n\n#### 4. R1 more\n\nx\n" \
             "## Definitions\n"
    out = gen.add_claim_lines(claims, {3: "LINE3", 4: "LINE4"})
    assert out.splitlines() == ["## The claims", "", "#### 3. R1 something", "", "detail", "",
                               "LINE3", "", "#### 4. R1 more", "", "x", "", "LINE4", "",
                               "## Definitions"]

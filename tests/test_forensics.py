"""The forensics search: its declaration, its marks, and the generated page from a tiny run."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from cartpos.analysis.stats import binomial_share
from cartpos.report import forensics as F
from cartpos.study.spec import load_study, study_from_dict
from conftest import load_script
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
    ones = np.ones(200)
    s = F.score(F.MARKS[0], {"total_reward": np.zeros(200), "converged": ones}, [], "v",
                "paper-code")
    assert s.k == 0 and s.n == 200
    text = F.share_text(s)
    assert text.startswith("0% (at most ") and "[0%, 0%]" not in text
    bound = float(text.removeprefix("0% (at most ").removesuffix("%)"))
    assert 1.7 <= bound <= 1.9  # Clopper-Pearson: 1 - 0.025 ** (1 / 200) = 1.83%
    one = F.score(F.MARKS[0], {"total_reward": np.r_[-468.0, np.zeros(199)], "converged": ones},
                  [], "v", "x")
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
    p = {"total_reward": np.array([-468.0, -490.0, -100.0, -495.0]), "converged": np.ones(4)}
    assert total.holds(p, []).tolist() == [True, True, False, False]  # 5%: 23.4 of -468
    assert F.score(total, p, [], "v", "x").distance == pytest.approx(11.0)  # median -479


def test_a_total_met_by_an_agent_still_learning_does_not_count():
    # the paper gives -468 once training is complete: an unconverged seed's -468 is chance
    total = next(m for m in F.MARKS if m.key == "R1-total")
    p = {"total_reward": np.array([-468.0, -468.0, -460.0, 0.0]),
         "converged": np.array([1.0, 0.0, 0.0, 1.0])}
    assert total.reproduced(p, []).tolist() == [True, False, False, False]
    s = F.score(total, p, [], "v", "euler", seeds=[5, 6, 7, 8])
    assert (s.k, s.n, s.seeds, s.hits) == (1, 4, (5, 6, 7, 8), (True, False, False, False))
    assert s.part == 0.75  # the table's aside: within 5%, converged or not
    assert total.aside[0] == total.loose_text and total.context_text


def _scored(variant, integ, hits, seeds=None, distance=0.0, spellings=None):
    hits = tuple(bool(h) for h in hits)
    seeds = tuple(range(len(hits))) if seeds is None else tuple(seeds)
    e = binomial_share(hits)
    return F.Score(variant, integ, e.value, (e.low, e.high), 0.0, distance, len(hits),
                   spellings=spellings or (variant,), size=1, k=sum(hits), seeds=seeds,
                   hits=hits)


def test_a_share_below_partly_does_not_rank_a_variant_above_a_nearer_one():
    one_seed = _scored("one seed", "euler", [1] + [0] * 199, distance=800.0)
    near = _scored("near", "euler", [0] * 200, distance=10.0)
    many = _scored("many", "euler", [1] * 24 + [0] * 176, distance=900.0)  # 12% >= 10%
    ranked = sorted([one_seed, near, many], key=F.rank_key)
    assert [s.variant for s in ranked] == ["many", "near", "one seed"]
    assert F.RANK_FLOOR == 0.1 and F.share_text(one_seed) == "0.5% [0.0%, 2.8%]"
    # a claim no variant holds on 10% still reports the largest share, not the first ranked
    results = {"R1-total": [near, one_seed]}
    assert "(best: 0.5% [" in F.claim_lines(results, 0.1)[4]


def test_a_claim_holds_on_a_seed_only_where_all_its_marks_do():
    # claim 6 is R1's cycle and its total: a variant holding each on half the seeds, but
    # never both on one seed, does not reproduce the claim; one holding both on one seed of
    # four reproduces it on that one (0.25), and is named
    assert F.CLAIM_MARKS[6] == ("R1-cycle", "R1-total")
    apart = {"R1-cycle": [1, 1, 0, 0], "R1-total": [0, 0, 1, 1]}
    together = {"R1-cycle": [1, 0, 0, 0], "R1-total": [1, 0, 1, 0]}
    text = {"R1-cycle": [0, 0, 0, 0], "R1-total": [0, 0, 0, 0]}
    results = {key: [_scored("apart", "euler", apart[key]),
                     _scored("together", "euler", together[key]),
                     _scored(F.TEXT, "paper-code", text[key], spellings=(F.TEXT,))]
               for key in apart}
    ranked = {s.variant: s for s in F.claim_scores(results)[6]}
    assert ranked["apart"].k == 0 and ranked["apart"].share == 0.0
    assert ranked["together"].k == 1 and ranked["together"].share == 0.25
    assert F.claim_scores(results)[6][0].variant == "together"
    line = F.claim_lines(results, 0.1)[6]
    assert "together (`euler`), reproducing it on 25%" in line and "apart" not in line
    # seeds are matched by value, not by position: seed 3 of one cell is seed 3 of the other
    a = _scored("x", "euler", [1, 0], seeds=[3, 4])
    b = _scored("x", "euler", [0, 1, 1], seeds=[4, 3, 9])
    both = F.claim_score([a, b])
    assert (both.seeds, both.hits, both.n) == ((3, 4), (True, False), 2)


def _generator():
    return load_script("docs/generate.py", "docs_generate")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny forensics study (four variants, 4 samples, seeds 0-2) and its store."""
    from cartpos.study.runner import run_study

    data = tomllib.loads(F.study_toml())
    keep = {F.TEXT, "ties last", "no 0 V action", "state rounded to 1 m"}
    data["arm"] = [a for a in data["arm"] if F.parse_arm(a["name"])[2] in keep]
    data["base"]["samples"] = 4
    data["seeds"] = "0:3"
    spec = study_from_dict(data, "tiny-forensics")
    store = tmp_path_factory.mktemp("forensics") / "f.sqlite"
    run_study(spec, store, progress=False)
    return spec, store


def test_page_and_claim_lines_from_a_tiny_run(tiny):
    spec, store = tiny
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
    assert "; the weaker statement: at r, from any step on 100% of the seeds of " in lines[10]
    claims = "## The claims\n\n#### 3. R1 something\n\ndetail\n\n#### 4. R1 more\n\nx\n" \
             "## Definitions\n"
    out = gen.add_claim_lines(claims, {3: "LINE3", 4: "LINE4"})
    assert out.splitlines() == ["## The claims", "", "#### 3. R1 something", "", "detail", "",
                               "LINE3", "", "#### 4. R1 more", "", "x", "", "LINE4", "",
                               "## Definitions"]


@pytest.mark.slow  # over a CPU-second of its own (DEVELOPERS.md, the quick loop)
def test_forensics_only_writes_its_page_and_lines_and_nothing_else(tiny, tmp_path):
    spec, store = tiny
    gen = _generator()
    docs = tmp_path / "docs"
    docs.mkdir()
    claims = ("# Claims\n\nGenerated by `python docs/generate.py` from `cartpos reproduce` "
              "(1000 seeds, commit `0c94255`): 89 s wall on 2 cores. Every number below comes "
              "from that run; rerun both commands to check it.\n\n## The claims\n\n"
              "#### 3. R1 trains\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n"
              f"{gen.VARIANT_LINE} (old): stale.\n\n#### 4. R1 reward\n\nkept\n")
    (docs / "claims.md").write_text(claims, encoding="utf-8")
    written = gen.forensics_only(store, spec, commit="abc1234", root=tmp_path)
    assert written == [docs / "forensics.md", docs / "claims.md"]
    assert sorted(p.name for p in docs.iterdir()) == ["claims.md", "forensics.md"]
    page = (docs / "forensics.md").read_text(encoding="utf-8")
    assert page == gen.forensics_page(store, spec, commit="abc1234")[0]
    assert "/tmp" not in page and "cartpos study run forensics" in page
    out = (docs / "claims.md").read_text(encoding="utf-8")
    assert "stale" not in out and out.count(gen.VARIANT_LINE) == 3  # in the note, claims 3, 4
    assert ("Every number below comes from that run, except the lines \"Best-matching "
            "implementation variant\", which name their own; rerun") in out
    assert "| 1 | 2 |\n\nBest-matching implementation variant ([forensics](forensics.md); its "\
        "own store: `cartpos study run forensics`" in out and "\n\nkept\n\nBest-matching" in out
    gen.forensics_only(store, spec, commit="abc1234", root=tmp_path)  # twice: the same page
    assert (docs / "claims.md").read_text(encoding="utf-8") == out

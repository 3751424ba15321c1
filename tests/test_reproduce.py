import json
import re
import sys
import types

import numpy as np
import pytest

from cartpos.cli.main import main
from cartpos.learn.train_config import TrainConfig
from cartpos.report import OUTPUT_FILES
from cartpos.report import build as build_mod
from cartpos.report.claims import CLAIMS, PAPER, verdict
from cartpos.report.extra_sections import baselines_section, beyond_section
from cartpos.report.findings import first_step_velocities, orbit_matches
from cartpos.report.html import markdown_to_html
from cartpos.report.paper_study import Settings, paper_study_spec, run_paper_study
from cartpos.study.store import open_reader
from conftest import TINY_REPRODUCE

REQUIRED = {"median", "ci_low", "ci_high", "fraction_holding", "verdict"}


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "results"
    assert main(["reproduce", "--seeds", "2", "--out", str(out), *TINY_REPRODUCE[:-1]]) == 0
    return out


@pytest.mark.slow
def test_small_run_writes_every_file(small_run):
    for name in OUTPUT_FILES:
        assert (small_run / name).exists(), name
    study = json.loads((small_run / "study" / "report.json").read_text())
    assert study["runs"] == {"done": 18, "total": 18}
    assert [len(s["arms"]) for s in study["per_stratum"]] == [9]  # no strata: one, of 9 arms
    assert "](figures/learning_curves.png)" in (small_run / "study" / "report.md").read_text()
    pngs = sorted((small_run / "figures").glob("*.png"))
    assert len(pngs) == 46  # 15 paper figures x 3 integrators + the dynamics figure
    for png in pngs:
        assert png.with_suffix(".csv").exists()
    assert not list(small_run.glob(".staging-*"))


@pytest.mark.slow
def test_claims_json_has_every_claim_and_integrator(small_run):
    items = json.loads((small_run / "claims.json").read_text())
    assert isinstance(items, list)
    assert [it["id"] for it in items] == list(range(1, 17))
    for it in items:
        assert {"id", "section", "text", "paper", "measured"} <= set(it)
        assert it["section"].startswith("§")
        assert set(it["measured"]) == {"paper-code", "euler", "exact"}
        for m in it["measured"].values():
            assert REQUIRED <= set(m)
            assert m["verdict"] in ("holds", "partly", "does not hold")
            assert 0.0 <= m["fraction_holding"] <= 1.0
    csv = (small_run / "claims.csv").read_text().splitlines()
    assert csv[0].startswith("id,section,integrator")


@pytest.mark.slow
def test_controller_claims_match_the_paper_under_euler(small_run):
    items = {it["id"]: it for it in json.loads((small_run / "claims.json").read_text())}
    for cid, key in ((1, "kp0.2_steps"), (2, "kp0.1_steps")):
        m = items[cid]["measured"]["euler"]
        assert m["median"] == PAPER[key][0]
        assert m["verdict"] == "holds"
        assert items[cid]["measured"]["paper-code"]["verdict"] == "does not hold"


@pytest.mark.slow
def test_html_is_self_contained(small_run):
    html = (small_run / "report.html").read_text()
    assert html.count("<img") == 46
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*https?://""", html, re.I)
    assert "http://" not in html and "https://" not in html
    assert not re.search(r"<link\b", html, re.I)
    assert not re.search(r"<script\b[^>]*\bsrc\s*=", html, re.I)
    srcs = re.findall(r"""<img[^>]*\bsrc="([^"]+)\"""", html)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)


@pytest.mark.slow
def test_report_states_seeds_and_definitions(small_run):
    md = (small_run / "report.md").read_text()
    assert "2 seeds (0..1)" in md
    for heading in ("## The dynamics finding", "## The claims", "## Definitions and the verdict",
                    "## The paper's comparison", "## P-controller against Q-learning"):
        assert heading in md
    assert "Converged after k samples" in md and "Changes significantly" in md
    cfg = json.loads((small_run / "config.json").read_text())
    assert cfg["settings"]["seeds"] == 2 and cfg["seeds"] == [0, 1]


@pytest.mark.slow
def test_same_seeds_same_claims_bytes_and_resume(tmp_path):
    args = ["--integrator", "paper-code", *TINY_REPRODUCE]
    # "a" trains one seed, then resumes with two: only the second seed is trained
    assert main(["reproduce", "--out", str(tmp_path / "a"), "--seeds", "1", *args]) == 0
    assert main(["reproduce", "--out", str(tmp_path / "a"), "--seeds", "2", *args]) == 0
    assert main(["reproduce", "--out", str(tmp_path / "b"), "--seeds", "2", *args]) == 0
    reader = open_reader(tmp_path / "a" / "paper.sqlite")
    assert sorted(reader.counts().values()) == [2, 2, 2]
    reader.close()
    # the resumed run says it trained 3 of its 6 runs (docs/generate.py keeps a full run's time)
    timing = json.loads((tmp_path / "a" / "timings.json").read_text())
    assert (timing["runs"], timing["trained_runs"]) == (6, 3)
    timing = json.loads((tmp_path / "b" / "timings.json").read_text())
    assert (timing["runs"], timing["trained_runs"]) == (6, 6)
    a = (tmp_path / "a" / "claims.json").read_bytes()
    assert a == (tmp_path / "b" / "claims.json").read_bytes()
    assert (tmp_path / "a" / "per_seed.csv").read_bytes() == \
        (tmp_path / "b" / "per_seed.csv").read_bytes()
    assert b"elapsed" not in a and b"_s\"" not in a
    items = json.loads(a)
    assert all(set(it["measured"]) == {"paper-code"} for it in items)
    assert not (tmp_path / "a" / "study").exists()  # --no-study-report


@pytest.mark.parametrize("args, match", [
    (["--seeds", "0"], "--seeds must be an integer >= 1"),
    (["--seeds", "2", "--integrator", "rk4"], "unknown integrator 'rk4'"),
    (["--seeds", "2", "--integrator", "euler", "--integrator", "euler"], "repeats"),
    (["--seeds", "2", "--integrator", "euler,euler"], "repeats"),
    (["--seeds", "3:5"], "reproduce trains the seeds 0 .. N-1"),
    (["--seeds", "0:0"], "is reversed or empty"),
    (["--seeds", "2", "--integrator", "euler", "--integrators", "exact"], "not both"),
    (["--seeds", "2", "--samples", "0"], "--samples"),
])
def test_bad_input_one_line_exit_2_no_files(tmp_path, capsys, args, match):
    out = tmp_path / "out"
    assert main(["reproduce", "--out", str(out), "--no-progress", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err
    assert not out.exists()


def test_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["reproduce", "--out", str(blocker), "--seeds", "1", *TINY_REPRODUCE]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a folder" in err
    assert blocker.read_text() == "x"


@pytest.mark.slow
def test_failure_while_writing_leaves_no_partial_files(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("old")

    def boom(*a, **k):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(build_mod, "markdown_to_html", boom)
    args = ["reproduce", "--out", str(out), "--seeds", "1", "--integrator", "paper-code",
            *TINY_REPRODUCE]
    with pytest.raises(RuntimeError, match="disk on fire"):
        main(args)
    # no report file, but the study's store keeps the trained runs for the next try, and
    # the store's artifact beside it the shown seed's kept rounds (complete: written atomically)
    from cartpos.study.kept_rounds import kept_path

    names = sorted(p.name for p in out.iterdir())
    kept = kept_path(out / "paper.sqlite")
    assert [n for n in names if not n.startswith("paper.sqlite") and n != kept.name] == \
        ["keep.txt"]
    with np.load(kept, allow_pickle=False) as npz:
        assert npz.files
    reader = open_reader(out / "paper.sqlite")
    assert sum(reader.counts().values()) == 3 and reader.integrity() == "ok"
    reader.close()


def test_reference_engine_matches_compiled():
    from cartpos.study.runner import train_configs

    configs = [TrainConfig(reward=r, integrator=i, seed=s, samples=3, dt=0.2)
               for r, i, s in (("sparse", "paper-code", 0), ("quadratic", "euler", 1),
                               ("tent", "exact", 2))]
    carts = np.array([[-1.01, 10.0]])
    fast = train_configs(configs, (1, 3), carts)
    for workers in (1, 2):
        ref = train_configs(configs, (1, 3), carts, engine="reference", workers=workers)
        for name in ("learning_curves", "round_totals", "round_lengths", "kept_positions",
                     "kept_voltages", "greedy_positions", "greedy_voltages", "greedy_rewards",
                     "greedy_terminated", "eval_positions", "eval_voltages", "eval_terminated",
                     "total_steps", "n_states"):
            np.testing.assert_array_equal(np.asarray(getattr(ref, name)),
                                          np.asarray(getattr(fast, name)), err_msg=name)
        r0, f0 = ref.greedy_rollout(0), fast.greedy_rollout(0)
        np.testing.assert_array_equal(r0.positions, f0.positions)


def test_published_cycles_are_orbits_only_of_paper_code():
    assert orbit_matches((10.0, 8.0), (-1.0, 1.0), 0.2, "paper-code")["matches"]
    assert orbit_matches((12.0, 13.0, 17.0), (1.0, 4.0, -5.0), 0.1, "paper-code")["matches"]
    for integ in ("euler", "exact", "semi-implicit"):
        assert not orbit_matches((10.0, 8.0), (-1.0, 1.0), 0.2, integ)["matches"]
        assert not orbit_matches((12.0, 13.0, 17.0), (1.0, 4.0, -5.0), 0.1, integ)["matches"]
    volts = np.arange(-5.0, 6.0)
    assert 40.0 in first_step_velocities("paper-code", volts)
    assert np.max(np.abs(first_step_velocities("euler", volts))) == pytest.approx(10.0)


def test_verdict_rule():
    assert verdict(0.6, (30.0, 40.0), 35.0, 0.0) == "holds"
    assert verdict(0.6, (30.0, 33.0), 35.0, 0.0) == "partly"
    assert verdict(0.6, (30.0, 33.0), 35.0, 2.0) == "holds"
    assert verdict(0.3, (30.0, 40.0), 35.0, 0.0) == "partly"
    assert verdict(0.05, (30.0, 40.0), 35.0, 0.0) == "does not hold"
    assert verdict(0.5, (np.nan, np.nan), None, 0.0) == "holds"
    assert [c.id for c in CLAIMS] == list(range(1, 17))


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    store = tmp_path_factory.mktemp("store") / "paper.sqlite"
    return run_paper_study(Settings(seeds=2, integrators=("paper-code",), samples=3), store)


def test_hooks_render_providers(tiny_study, tmp_path, monkeypatch):
    opt = types.ModuleType("cartpos.control.optimal")
    opt.optimum_summary = lambda params, integ, volts, steps: {
        "min_time_steps": {"0.1": 1, "1": 1, "rest": 1},
        "best_total_reward": {"quadratic": 0.0, "tent": 245.0, "sparse": 250.0}}
    opt.baseline_rollouts = lambda params, integ, steps: {}
    fin = types.ModuleType("cartpos.report.beyond")
    seen = {}

    def beyond(out, seeds, integs, quick, deep, store_dir=None, progress=None):
        seen["out"], seen["deep"], seen["store_dir"] = out, deep, store_dir
        return {"markdown": "Finer grids.\n\n![map](maps/a.png)"}

    fin.beyond_the_paper = beyond
    monkeypatch.setitem(sys.modules, "cartpos.control.optimal", opt)
    monkeypatch.setitem(sys.modules, "cartpos.report.beyond", fin)
    ctx = {"study": tiny_study, "out_dir": tmp_path, "seeds": 2, "integrators": ["paper-code"],
           "quick": True, "voltages": tuple(float(v) for v in range(-5, 6)), "steps": 50}
    md = baselines_section(ctx)
    assert md.startswith("## Baselines") and "| paper-code | R3 | 0.2 | 1 |" in md
    assert "| paper-code | 1 | 1 | 1 | none |" in md  # the stub proves nothing
    expected = "## Beyond the paper\n\nFiner grids.\n\n![map](beyond/maps/a.png)\n"
    assert beyond_section(ctx) == expected
    assert seen["out"] == tmp_path / "beyond" and seen["deep"] is False


@pytest.mark.slow
def test_baselines_list_the_proven_minimum_times(tiny_study, tmp_path):
    # the real optimum under paper-code: V = 5 puts the cart at r after one step (10 m in
    # 0.2 s at 50 m/s); a second step with V = 0 brings the velocity to 0 (v' = v + (-v + 0))
    ctx = {"study": tiny_study, "out_dir": tmp_path, "seeds": 2, "integrators": ["paper-code"],
           "quick": True, "voltages": tuple(float(v) for v in range(-5, 6)), "steps": 50}
    assert "| paper-code | 1 | 1 | 2 | all |" in baselines_section(ctx)


def test_markdown_to_html_subset(tmp_path):
    from PIL import Image

    Image.new("RGB", (2, 2)).save(tmp_path / "a.png")
    md = ("# Title\n\nSome **bold** and `code` and [a link](https://example.org).\n\n"
          "| a | b |\n|---|---|\n| 1 \\| 2 | *x* |\n\n- one\n- two\n\n![alt](a.png)\n\n"
          "![gone](missing.png)\n\n```\nx < y\n```\n")
    html = markdown_to_html(md, tmp_path, title="t")
    assert "<h1>Title</h1>" in html and "<strong>bold</strong>" in html
    assert "<td>1 | 2</td>" in html and "<em>x</em>" in html
    assert re.search(r"<ul>\s*<li>one</li>\s*<li>two</li>\s*</ul>", html)
    assert 'src="data:image/png;base64,' in html and "missing image" in html
    assert "x &lt; y" in html and "href" not in html
    assert "a link (https://example.org)" in html
    # CommonMark (markdown-it-py): a code span keeps ** as it is
    expr = markdown_to_html("`-(x_next - r)**2 - 0.5*V**2`", tmp_path)
    assert "<code>-(x_next - r)**2 - 0.5*V**2</code>" in expr and "<strong>" not in expr


def test_shown_seed_rerun_is_the_same_run(tiny_study):
    for g in tiny_study.groups["paper-code"].values():
        np.testing.assert_array_equal(g.shown.learning_curves[0], g.batch.learning_curves[0])
        np.testing.assert_array_equal(g.shown.greedy_positions[0], g.batch.greedy_positions[0])
        assert len(g.per_seed["final_reward"]) == 2


def test_paper_study_file_is_the_papers_protocol():
    settings = Settings(seeds=3)
    spec = paper_study_spec(settings)
    assert spec.n_runs == 3 * 3 * 3 and spec.eval_carts == ((-1.01, 10.0),)
    for integ in settings.integrators:
        for run in ("R1", "R2", "R3"):
            assert spec.find(run, integrator=integ).config == settings.config(run, integ, 0)
    assert [spec.find(r, integrator="euler").exit_within for r in ("R1", "R2", "R3")] == \
        [10, 40, 10]


@pytest.mark.slow
def test_small_run_leaves_no_journal_beside_its_store(small_run):
    stores = list(small_run.rglob("*.sqlite"))
    assert stores, "reproduce keeps its store in --out"
    left = [p.name for p in small_run.rglob("*") if p.name.endswith(("-wal", "-shm"))]
    assert left == []

"""The README and the docs render as CommonMark (with tables) without broken tables."""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
from pathlib import Path

import pytest
import yaml
from markdown_it import MarkdownIt

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _cells(line: str) -> int:
    """Number of cells of a GFM table row (unescaped pipes, code spans kept whole)."""
    body = re.sub(r"`[^`]*`", "x", line.strip())
    body = re.sub(r"\\\|", "x", body)
    if body.startswith("|"):
        body = body[1:]
    if body.endswith("|"):
        body = body[:-1]
    return body.count("|") + 1


def table_problems(text: str) -> list[str]:
    """Tables whose rows do not all have the header's column count, and tables that follow
    another with nothing between them (no heading, no caption paragraph), as readable messages
    (empty if the page is fine)."""
    md = MarkdownIt("commonmark").enable("table")
    tokens = md.parse(text)
    lines = text.splitlines()
    problems: list[str] = []
    last_table_end: int | None = None
    heading_since = True
    for tok in tokens:
        if tok.type in ("heading_open", "paragraph_open") and tok.level == 0:
            heading_since = True
        if tok.type != "table_open":
            continue
        start, end = tok.map
        rows = [ln for ln in lines[start:end] if ln.strip()]
        width = _cells(rows[0])
        for k, row in enumerate(rows[1:], start=start + 2):
            if _cells(row) != width:
                problems.append(f"line {k}: {_cells(row)} cells in a table of {width} columns")
        if last_table_end is not None and not heading_since:
            problems.append(f"line {start + 1}: a table follows the table ending at line "
                            f"{last_table_end} with no heading or caption between them")
        last_table_end, heading_since = end, False
    return problems


def test_checker_catches_merged_tables():
    merged = "| a | b |\n|---|---|\n| 1 | 2 |\n| c | d | e |\n|---|---|---|\n"
    assert any("3 cells" in p for p in table_problems(merged))
    back_to_back = "| a |\n|---|\n| 1 |\n\n| b |\n|---|\n| 2 |\n"
    assert any("no heading or caption" in p for p in table_problems(back_to_back))
    fine = "# A\n\n| a | `x|y` |\n|---|---|\n| 1 | 2 |\n\n## B\n\n| b |\n|---|\n| 2 |\n"
    assert table_problems(fine) == []
    captioned = "| a |\n|---|\n| 1 |\n\nThe second table:\n\n| b |\n|---|\n| 2 |\n"
    assert table_problems(captioned) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_page_tables_are_well_formed(page):
    assert table_problems(page.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_and_images_exist(page):
    text = page.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" in target or target.startswith("mailto:"):
            continue
        assert (page.parent / target).exists(), f"{page.name} links to missing {target}"


def test_license_and_citation():
    assert "MIT License" in (ROOT / "LICENSE").read_text(encoding="utf-8")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0"
    ids = cff["preferred-citation"]["identifiers"]
    assert any("2105.11617" in i["value"] for i in ids)


# ---------------------------------------------------------------------- generated pages
def _generator():
    spec = importlib.util.spec_from_file_location("docs_generate", ROOT / "docs" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _headings(text: str, stop: str | None = None) -> list[str]:
    out = []
    for line in text.splitlines():
        if stop is not None and line.strip() == stop:
            break
        if line.startswith("#"):
            out.append(line.strip())
    return out


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """README.md and docs/ regenerated, in a copy, from a tiny `cartpos reproduce` run."""
    from cartpos.cli.main import main

    root = tmp_path_factory.mktemp("docs-root")
    shutil.copy(ROOT / "README.md", root / "README.md")
    shutil.copytree(ROOT / "docs", root / "docs")
    results = root / "results"
    assert main(["reproduce", "--seeds", "2", "--samples", "4", "--integrator", "paper-code",
                 "--no-progress", "--no-study-report", "--out", str(results)]) == 0
    gen = _generator()
    gen.generate(results, root=root)
    return gen, root


@pytest.mark.slow
def test_generated_pages_keep_the_committed_structure(generated):
    gen, root = generated
    for name in gen.PAGES:
        committed = (ROOT / "docs" / name).read_text(encoding="utf-8")
        fresh = (root / "docs" / name).read_text(encoding="utf-8")
        assert _headings(committed) == _headings(fresh), name
        assert fresh.splitlines()[2].startswith("Generated by `python docs/generate.py` from "
                                                "`cartpos reproduce` (2 seeds")
        assert table_problems(fresh) == []
        for target in re.findall(r"\]\((img/[^)]+)\)", fresh):
            assert (root / "docs" / target).exists(), target


@pytest.mark.slow
def test_generation_without_deep_keeps_the_deep_section(generated):
    gen, root = generated
    deep = f"## {gen.DEEP_SECTION}"
    committed = (ROOT / "docs" / "beyond.md").read_text(encoding="utf-8")
    fresh = (root / "docs" / "beyond.md").read_text(encoding="utf-8")
    assert deep in committed
    assert committed[committed.index(deep):] == fresh[fresh.index(deep):]
    # and the claims page keeps the forensics study's line under each claim
    kept = gen.kept_variant_lines(ROOT / "docs" / "claims.md")
    assert kept and gen.kept_variant_lines(root / "docs" / "claims.md") == kept


@pytest.mark.slow
def test_generated_readme_blocks_only(generated):
    _, root = generated
    committed = (ROOT / "README.md").read_text(encoding="utf-8")
    fresh = (root / "README.md").read_text(encoding="utf-8")
    block = re.compile(r"(<!-- generated: [\w-]+ -->\n).*?(<!-- end generated -->)", re.S)
    assert block.sub(r"\1\2", committed) == block.sub(r"\1\2", fresh)  # prose untouched
    rows = [[ln for ln in text.split("<!-- generated: claims -->")[1].splitlines()
             if re.match(r"\| \d+ \|", ln)] for text in (committed, fresh)]
    assert [r.split("|")[1] for r in rows[0]] == [r.split("|")[1] for r in rows[1]]
    assert len(rows[0]) == 16
    assert "The default run (1000 seeds)" in committed and " s wall on " in committed


def _block(text: str, name: str) -> str:
    start = text.index(f"<!-- generated: {name} -->")
    return text[start:text.index("<!-- end generated -->", start)]


@pytest.mark.slow
def test_readme_findings_agree_with_the_run(generated):
    """Each number of the findings block is the run's own, recomputed here from its files."""
    import csv

    from cartpos.control.optimal import best_total_reward
    from cartpos.core.dynamics import CartParams

    _, root = generated
    results = root / "results"
    block = _block((root / "README.md").read_text(encoding="utf-8"), "findings")
    config = json.loads((results / "config.json").read_text(encoding="utf-8"))
    claims = {c["id"]: c for c in json.loads((results / "claims.json").read_text("utf-8"))}
    with open(results / "per_seed.csv", newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if r["integrator"] == "paper-code"]
    n = len({r["seed"] for r in rows})
    best, reach = [], []
    for run in ("R1", "R2", "R3"):
        c = config["runs"][run]
        value = best_total_reward(CartParams(alpha=c["alpha"], beta=c["beta"], dt=c["dt"],
                                             target=c["target"]), "paper-code",
                                  c["reward"]).value
        mine = [float(r["total_reward"]) for r in rows if r["run"] == run]
        best.append(f"{run} {value:g}")
        reach.append(f"{100 * sum(t >= value - 1e-9 for t in mine) / len(mine):.0f}%")
    assert f"The best totals over 50 steps are {', '.join(best)} (proven" in block
    assert (f"reach them on {reach[0]} (R1), {reach[1]} (R2) and {reach[2]} (R3) of {n} seeds"
            in block)
    cycles = [round(claims[k]["measured"]["paper-code"]["parts"][0]["fraction_holding"] * n)
              for k in (6, 8)]
    assert f"appear on {cycles[0]} (10/8) and {cycles[1]} (12/13/17) of {n} seeds" in block
    holds = [i for i in ("paper-code",) if all(
        claims[k]["measured"][i]["verdict"] == "holds" for k in (1, 2))]
    assert ("match no integrator." in block) == (not holds)


def test_readme_findings_of_the_committed_run():
    """The committed README's findings name the claims table's verdicts beside them."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block, table = _block(text, "findings"), _block(text, "claims")
    rows = {int(ln.split("|")[1]): ln for ln in table.splitlines() if re.match(r"\| \d+ \|", ln)}
    p_rows = [rows[1].split("|"), rows[2].split("|")]
    integrators = ["paper-code", "euler", "exact"]
    holding = [integ for k, integ in enumerate(integrators)
               if all("**holds**" in r[5 + k] for r in p_rows)]
    assert holding == ["euler"]
    assert "match `euler` and no other integrator" in block


def test_readme_install_sizes_are_the_committed_measurement():
    gen = _generator()
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert gen.install_sizes().strip() in _block(text, "install-size")
    record = json.loads(gen.INSTALL_SIZES.read_text(encoding="utf-8"))
    assert {t["target"] for t in record["targets"]} >= {".", ".[deep]", ".[test,deep]"}
    assert record["index"] == "PyPI"


def test_no_page_or_code_names_a_package_registry_s_web_host():
    """README, docs, benchmarks and the code say "PyPI", never the index's address."""
    host = re.compile(r"pypi\.(org|io)|pythonhosted")
    paths = [ROOT / "README.md", *(ROOT / "docs").rglob("*.md"), *(ROOT / "docs").rglob("*.py"),
             *(ROOT / "benchmarks").rglob("*.py"), *(ROOT / "benchmarks").rglob("*.json"),
             *(ROOT / "src").rglob("*.py"), ROOT / "pyproject.toml"]
    found = [f"{p.relative_to(ROOT)}:{n}" for p in paths if p.is_file()
             for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if host.search(line)]
    assert found == []
    gen = _generator()
    assert gen.index_name("PyPI") == "PyPI"
    assert "://" not in gen.index_name("https://example.invalid/simple")


def test_a_resumed_run_does_not_publish_its_time(tmp_path):
    gen = _generator()
    timing = {"total_s": 1.0, "train_s": 0.5, "figures_s": 0.1, "cores": 2, "runs": 90,
              "trained_runs": 0}
    (tmp_path / "timings.json").write_text(json.dumps(timing), encoding="utf-8")
    assert gen.resumed(tmp_path)
    timing["trained_runs"] = 90
    (tmp_path / "timings.json").write_text(json.dumps(timing), encoding="utf-8")
    assert not gen.resumed(tmp_path)


def test_a_first_runs_time_says_it_compiled_the_engine(tmp_path):
    gen = _generator()
    timing = {"total_s": 90.0, "train_s": 30.0, "figures_s": 20.0, "cores": 2, "runs": 90,
              "trained_runs": 90, "engine_s": 12.4, "peak_rss_mib": 700.0}
    (tmp_path / "timings.json").write_text(json.dumps(timing), encoding="utf-8")
    text = gen.run_time(tmp_path)
    assert text.startswith("The default run (1000 seeds), a first run with an empty numba "
                           "cache, took 90 s wall on 2 cores (compiling the engine 12 s, "
                           "training 18 s, figures 20 s)")
    assert "peaked at 700 MiB" in text
    timing["engine_s"] = 0.1  # loaded from the cache
    (tmp_path / "timings.json").write_text(json.dumps(timing), encoding="utf-8")
    assert gen.run_time(tmp_path).startswith("The default run (1000 seeds) took 90 s wall on "
                                             "2 cores (training 30 s, figures 20 s)")


def _compile_record(folder, name: str, train: float, expr: float, load: float) -> None:
    figures = {f"{k}_{kind}": {"value": v, "unit": unit, "what": k}
               for k, cpu in (("first_train", train), ("first_expression", expr))
               for kind, v, unit in (("compile_cpu_s", cpu, "CPU-s"),
                                     ("cold_wall_s", 3 * cpu, "s"))}
    rec = {"name": name, "command": f"python benchmarks/bench_compile.py ({name})",
           "commit": "abc1234", "date": "2026-12-21 08:30 UTC", "cores": 2,
           "load_start": [load, 0, 0], "load_end": [load + 1, 0, 0], "note": None,
           "figures": figures, "data": {"hogs": 2 if "loaded" in name else 0}}
    (folder / f"{name}.json").write_text(json.dumps(rec), encoding="utf-8")


def test_compile_table_puts_quiet_beside_loaded(tmp_path):
    gen = _generator()
    assert gen.compile_block(tmp_path).startswith("No record yet")
    _compile_record(tmp_path, "compile", 8.04, 7.0, 0.5)
    _compile_record(tmp_path, "compile-loaded", 13.7, 12.2, 4.25)
    table = gen.compile_block(tmp_path)
    assert table.startswith("No hog beside it: `python benchmarks/bench_compile.py "
                            "(compile)` at `abc1234` on 2026-12-21 08:30 UTC, 2 cores, load "
                            "0.5 at the start, 1.5 at the end.\n2 CPU hogs beside it: ")
    assert "| first result | no hog (load 0.5) | 2 CPU hogs (load 4.2) |" in table
    assert ("| built-in reward (first train) | 8.04 CPU-s, 24.1 s wall | 13.7 CPU-s, "
            "41.1 s wall |") in table


def test_compile_note_quotes_quiet_and_loaded(tmp_path):
    gen = _generator()
    assert "not measured" in gen.compile_note(tmp_path)
    _compile_record(tmp_path, "compile", 37.4, 39.0, 0.5)
    note = gen.compile_note(tmp_path)
    assert note == (" The first run after an install also compiles the engine: 37.4 CPU-s for "
                    "a first train, 39.0 CPU-s more for a first expression with no hog beside "
                    "it, load average 0.5 at the start and 1.5 at the end (`python "
                    "benchmarks/bench_compile.py (compile)`, 2026-12-21).")
    _compile_record(tmp_path, "compile-loaded", 50.0, 45.0, 6.0)
    assert ("; 50.0 CPU-s for a first train, 45.0 CPU-s more for a first expression with 2 "
            "CPU hogs beside it, load average 6 at the start and 7 at the end") \
        in gen.compile_note(tmp_path, first=True)


DOCS_STUDY_TOML = """
name = "tiny-shaping"
seeds = "0:3"
strata = ["integrator"]
[base]
samples = 3
[grid]
integrator = ["paper-code", "euler"]
[[arm]]
name = "R1"
reward = "quadratic"
[[arm]]
name = "R1 + effort penalty"
reward_expr = "-(x_next - r)**2 - 0.5*V**2"
"""


@pytest.mark.slow
def test_study_page_renders_from_a_tiny_run(tmp_path, monkeypatch):
    """`python docs/generate.py --study-report DIR` writes docs/<study>.md and nothing else."""
    from cartpos.cli.main import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(DOCS_STUDY_TOML)
    assert main(["study", "run", "tiny.toml", "--no-progress"]) == 0
    assert main(["study", "report", "tiny.toml", "--out", "rep"]) == 0
    root = tmp_path / "root"
    shutil.copytree(ROOT / "docs", root / "docs")
    before = {p.name: p.read_bytes() for p in (root / "docs").glob("*.md")}
    gen = _generator()
    path = gen.study_page(tmp_path / "rep", root=root, commit="abc1234")
    assert path == root / "docs" / "tiny-shaping.md"
    text = path.read_text(encoding="utf-8")
    heads = _headings(text)
    assert heads[:3] == ["# Study `tiny-shaping`: tiny-shaping", "## What it shows",
                         "## Scorecard: the task"]
    assert "## How well each arm optimizes its own reward" in heads
    assert "## Stratum: paper-code" in heads and "## Stratum: euler" in heads
    assert "## Files" not in heads and "commit `abc1234`" in text
    assert "`-(x_next - r) ** 2 - 0.5 * V ** 2`" in text
    assert "- R1 + effort penalty against R1, on the normalized greedy return: " in text
    assert table_problems(text) == []
    for target in re.findall(r"\]\((img/[^)]+)\)", text):
        assert (root / "docs" / target).exists(), target
    after = {p.name: p.read_bytes() for p in (root / "docs").glob("*.md")}
    assert {k: v for k, v in after.items() if k != "tiny-shaping.md"} == before
    assert str(tmp_path) not in text  # no path of the machine that ran it

"""The README and the docs render as CommonMark (with tables) without broken tables."""

from __future__ import annotations

import importlib.util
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
        deep = f"## {gen.DEEP_SECTION}"  # only a --deep run adds it
        assert _headings(committed, stop=deep) == _headings(fresh), name
        assert fresh.splitlines()[2].startswith("Generated by `python docs/generate.py` from "
                                                "`cartpos reproduce` (2 seeds")
        assert table_problems(fresh) == []
        for target in re.findall(r"\]\((img/[^)]+)\)", fresh):
            assert (root / "docs" / target).exists(), target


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
    assert "The default run (1000 seeds) took" in committed

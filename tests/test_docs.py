"""The README and the docs render as CommonMark (with tables) without broken tables."""

from __future__ import annotations

import re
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
    """Tables whose rows do not all have the header's column count, and tables with no heading
    between them, as readable messages (empty if the page is fine)."""
    md = MarkdownIt("commonmark").enable("table")
    tokens = md.parse(text)
    lines = text.splitlines()
    problems: list[str] = []
    last_table_end: int | None = None
    heading_since = True
    for tok in tokens:
        if tok.type == "heading_open":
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
                            f"{last_table_end} with no heading between them")
        last_table_end, heading_since = end, False
    return problems


def test_checker_catches_merged_tables():
    merged = "| a | b |\n|---|---|\n| 1 | 2 |\n| c | d | e |\n|---|---|---|\n"
    assert any("3 cells" in p for p in table_problems(merged))
    back_to_back = "| a |\n|---|\n| 1 |\n\n| b |\n|---|\n| 2 |\n"
    assert any("no heading" in p for p in table_problems(back_to_back))
    fine = "# A\n\n| a | `x|y` |\n|---|---|\n| 1 | 2 |\n\n## B\n\n| b |\n|---|\n| 2 |\n"
    assert table_problems(fine) == []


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

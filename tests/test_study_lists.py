"""The lists of shipped studies come from the study folder: --help, README and docs/studies.md."""

from __future__ import annotations

import re
from pathlib import Path

from cartpos.cli.main import build_parser
from cartpos.study.spec import builtin_studies, shipped_titles
from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "src" / "cartpos" / "study" / "studies"


def _generator():
    return load_script("docs/generate.py", "docs_generate")


def _block(text: str, name: str) -> str:
    start = text.index(f"<!-- generated: {name} -->")
    return text[start:text.index("<!-- end generated -->", start)].split("\n", 1)[1].strip()


def _folder_names() -> set[str]:
    return {p.stem for p in FOLDER.iterdir() if p.is_file()}


def test_the_folder_is_what_the_code_ships():
    assert (ROOT / "studies").resolve() == FOLDER.resolve()  # the checkout's studies/ link
    assert {p.suffix for p in FOLDER.iterdir() if p.is_file()} == {".toml"}
    assert set(builtin_studies()) == _folder_names() == set(shipped_titles())
    assert len(_folder_names()) >= 7


def test_study_help_lists_every_file_in_the_folder(capsys):
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = sub.choices["study"].format_help()
    listed = re.findall(r"^  (\S+)  +(.+)$", text.split("built-in studies:\n", 1)[1],
                        flags=re.MULTILINE)
    names = {name for name, _ in listed if name in _folder_names()}
    assert names == _folder_names()
    for name, title in shipped_titles().items():
        assert f"  {name}" in text and title in text, name


def test_readme_and_studies_page_list_the_folder():
    gen = _generator()
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    page = (ROOT / "docs" / "studies.md").read_text(encoding="utf-8")
    names = _block(readme, "shipped-studies-names")
    assert names == gen.shipped_studies_names()
    assert set(re.findall(r"`([^`]+)`", names)) == _folder_names()
    listing = _block(page, "shipped-studies")
    assert listing == gen.shipped_studies_list()
    assert set(re.findall(r"^- `([^`]+)`:", listing, flags=re.MULTILINE)) == _folder_names()


def test_write_lists_rewrites_a_stale_list(tmp_path):
    gen = _generator()
    for path, _ in gen.LISTS.values():
        target = tmp_path / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text("before\n<!-- generated: shipped-studies -->\n`paper`\n"
                          "<!-- end generated -->\n<!-- generated: shipped-studies-names -->\n"
                          "`paper`.\n<!-- end generated -->\nafter\n", encoding="utf-8")
    gen.write_lists(tmp_path)
    text = (tmp_path / "docs" / "studies.md").read_text(encoding="utf-8")
    assert _block(text, "shipped-studies") == gen.shipped_studies_list()
    assert text.startswith("before\n") and text.endswith("after\n")

"""A study report's HTML fits a 1400 px window: split tables (quick) and a real browser (slow)."""

import itertools

import pytest

from cartpos.report import study_report as report_mod
from conftest import load_script


def _layout_module():
    return load_script("benchmarks/html_layout.py", "html_layout")


def test_a_wide_table_is_split_into_parts_that_keep_median_and_iqm_together():
    header = ["arm"] + [h for k in range(10) for h in (f"c{k}: median", "IQM")] + ["share"]
    rows = [["A"] + ["1"] * 21, ["B"] + ["2"] * 21]
    lines = report_mod._table(header, rows)
    heads = [ln for ln, nxt in itertools.pairwise(lines) if nxt.startswith("|---")]
    # 22 columns, pairs kept whole, at most 8 with the repeated "arm": 7 + 7 + 7 + 4
    assert [h.count("|") - 1 for h in heads] == [7, 7, 7, 4]
    for h in heads:
        cells = [c.strip() for c in h.strip("|").split("|")]
        assert cells[0] == "arm" and len(cells) <= report_mod.MAX_COLUMNS
        assert cells[1] != "IQM"  # an IQM never opens a part: it stays with its median
    assert sum(ln.startswith("| A ") for ln in lines) == 4
    # a narrow table stays one table
    assert sum(ln.startswith("|---") for ln in report_mod._table(["a", "b"], [["x", "y"]])) == 1


@pytest.mark.slow
def test_the_html_report_fits_1400_px_in_headless_chromium(tmp_path):
    layout = _layout_module()
    if layout.browser() is None:
        pytest.skip("no Chromium (apt-get install chromium)")
    page = layout.small_report(tmp_path)
    shot = tmp_path / "report.png"
    m = layout.measure(page, 1400, 2000, screenshot=shot)
    assert m["tables"] >= 5 and m["fits"], m
    assert shot.stat().st_size > 10_000
    # the check can fail: the same page in a 700 px window needs a horizontal scroll
    assert not layout.measure(page, 700, 2000)["fits"]

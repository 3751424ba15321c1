"""The words around the report's numbers: a rerun line that parses, real paths, plain findings."""

from __future__ import annotations

import shlex
import time
from types import SimpleNamespace

import pytest

from cartpos.cli.main import build_parser
from cartpos.cli.reproduce import settings_from_args
from cartpos.infra import wallclock
from cartpos.report.beyond import ROBUSTNESS_CELLS, ROBUSTNESS_DIR, path_link
from cartpos.report.extra_sections import BEYOND_DIR, prefix_links
from cartpos.report.findings import R1_ORDER, R2_ORDER, orbit_matches
from cartpos.report.markdown import files_section, orbit_words, wall_time
from cartpos.report.paper_study import Settings

SETTINGS = [
    Settings(seeds=1000),
    Settings(seeds=3, integrators=("exact",)),
    Settings(seeds=2, integrators=("euler", "paper-code"), samples=4),
    Settings(seeds=5, engine="reference"),
]


@pytest.mark.parametrize("settings", SETTINGS, ids=lambda s: " ".join(s.command()[2:]))
def test_the_rerun_line_parses_back_to_the_settings(settings):
    lines = files_section(SimpleNamespace(settings=settings))
    cmd = lines[lines.index("```") + 1]
    argv = shlex.split(cmd)
    assert argv[:2] == ["cartpos", "reproduce"] and "--integrators" not in argv
    args = build_parser().parse_args(argv[1:])
    assert settings_from_args(args) == settings


def test_orbit_cells_do_not_contradict_themselves():
    cells = {integ: orbit_words(orbit_matches(*R1_ORDER, 0.2, integ), R1_ORDER[0])
             for integ in ("paper-code", "euler", "exact")}
    assert cells["paper-code"] == "yes: the orbit is 10, 8"
    assert cells["euler"].startswith("no: its orbit is 10, ") and cells["euler"].endswith(
        ", not 10, 8")
    r2 = orbit_words(orbit_matches(*R2_ORDER, 0.1, "paper-code"), R2_ORDER[0])
    assert r2 == "yes: the orbit is 12, 13, 17"
    assert "drift 0" not in " ".join(cells.values())


def test_beyond_paths_in_the_report_name_the_folder_written():
    text = prefix_links(f"heatmaps in {path_link(ROBUSTNESS_DIR + '/')}; cells in "
                        f"{path_link(ROBUSTNESS_CELLS)}", BEYOND_DIR)
    assert text == ("heatmaps in [`beyond/robustness/`](beyond/robustness/); cells in "
                    "[`beyond/robustness_cells.csv`](beyond/robustness_cells.csv)")


def test_wall_is_the_process_s(monkeypatch):
    assert wall_time({"total_s": 2.0, "wall_s": 3.5}) == 3.5
    assert wall_time({"total_s": 2.0}) == 2.0  # a record from before wall_s
    monkeypatch.setattr(wallclock, "_STARTED", None)
    t0 = time.perf_counter()
    assert wallclock.command_wall_s() is None and 0 <= wallclock.wall_s(t0) < 1
    wallclock.start_command(whole_process=True)
    age = wallclock.process_start_age()
    assert age is not None and wallclock.command_wall_s() == pytest.approx(age, abs=0.1)
    wallclock.start_command(whole_process=False)
    assert wallclock.command_wall_s() < 0.1

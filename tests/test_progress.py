"""The stage-weighted progress bar of ``cartpos reproduce`` and ``cartpos study report``."""

from __future__ import annotations

import json

import pytest

from cartpos.report.progress import DEFAULT_COSTS, StageBar, measured_costs


def test_stages_move_the_bar_by_their_cost_and_parts_within_them(capsys):
    bar = StageBar({"short": 1.0, "long": 3.0}, "test", disable=False, lines=False)
    with bar.stage("short"):
        assert bar.bar.n == 0.0
    assert bar.bar.n == pytest.approx(1.0)
    with bar.stage("long"):
        bar.part(0.5, "half way")
        assert bar.bar.n == pytest.approx(2.5)  # 1 + 0.5 * 3
        bar.part(0.25)  # never backwards
        assert bar.bar.n == pytest.approx(2.5)
        bar.part(7.0)  # clipped to the stage
        assert bar.bar.n == pytest.approx(4.0)
    bar.part(0.5)  # outside a stage: nothing
    assert bar.bar.n == pytest.approx(4.0)
    bar.close()
    err = capsys.readouterr().err
    assert "long: half way" in err and "100%" in err


def test_an_exception_in_a_stage_still_ends_it():
    bar = StageBar({"a": 2.0}, "test")
    with pytest.raises(RuntimeError, match="boom"), bar.stage("a"):
        raise RuntimeError("boom")
    assert bar.n == pytest.approx(2.0)
    bar.close()


def test_costs_come_from_a_previous_run_of_the_same_size(tmp_path):
    assert measured_costs(tmp_path, 9000) == DEFAULT_COSTS  # no timings yet
    (tmp_path / "timings.json").write_text(json.dumps(
        {"runs": 9000, "figures_s": 30.0, "sections_s": {"beyond": 40.0, "study": -1}}))
    costs = measured_costs(tmp_path, 9000)
    assert (costs["figures"], costs["beyond"]) == (30.0, 40.0)
    assert costs["study report"] == DEFAULT_COSTS["study report"]  # not a cost: ignored
    assert measured_costs(tmp_path, 450) == DEFAULT_COSTS  # another size of run
    deep = measured_costs(tmp_path, 9000, deep=True, deep_cost=100.0)
    assert deep["beyond"] == DEFAULT_COSTS["beyond"] + 100.0  # that run was not --deep
    (tmp_path / "timings.json").write_text("{not json")
    assert measured_costs(tmp_path, 9000) == DEFAULT_COSTS


def test_a_failure_clears_the_bar_so_its_error_stays_one_line(capsys):
    import time

    bar = StageBar({"a": 1.0}, "test", lines=False)
    with pytest.raises(RuntimeError, match="bad row"):
        try:
            with bar.stage("a"):
                time.sleep(0.6)  # past the bar's delay: it is on screen
                bar.part(0.5, "reading")
                raise RuntimeError("bad row")
        finally:
            bar.close()
    err = capsys.readouterr().err
    assert "reading" in err and "\n" not in err  # drawn, then cleared with \r, no line left


def test_the_time_left_falls_through_a_stage_that_reports_no_parts():
    now = [0.0]
    bar = StageBar({"statistics": 10.0, "report": 2.0}, "t", disable=True, clock=lambda: now[0])
    with bar.stage("statistics"):
        assert bar.eta_s() == pytest.approx(12.0)
        now[0] += 4.0  # no part() reported: its time says 40 % of it is done
        assert bar.eta_s() == pytest.approx(6.0 + 2.0)
        bar.part(0.8)  # a report further than the time wins
        assert bar.eta_s() == pytest.approx((2.0 + 2.0) * 4.0 / 8.0)
        now[0] += 100.0  # far over its estimate: still some time left, never none
        assert bar.eta_s() > 0.0


def test_a_reused_stage_is_no_measure_of_its_cost_and_estimates_replace_defaults(tmp_path):
    (tmp_path / "timings.json").write_text(json.dumps(
        {"runs": 9000, "figures_s": 0.01, "sections_s": {"study": 0.02, "beyond": 40.0},
         "reused": ["figures", "study report"]}))
    costs = measured_costs(tmp_path, 9000, estimates={"study report": 90.0})
    assert costs["figures"] == DEFAULT_COSTS["figures"]  # linked, not drawn: not its cost
    assert costs["study report"] == 90.0  # the size's estimate, not the link's 0.02 s
    assert costs["beyond"] == 40.0  # built: measured


def test_a_fast_first_stage_does_not_make_a_long_one_read_as_seconds():
    """Loading took 0.1 s of its 10 s estimate: 100 s of statistics still read >= 50 s."""
    from cartpos.report.progress import ETA_FLOOR, StageBar

    now = [0.0]
    bar = StageBar({"loading": 10.0, "statistics": 100.0}, "x", disable=True,
                   clock=lambda: now[0])
    with bar.stage("loading"):
        now[0] += 0.1
    with bar.stage("statistics"):
        assert bar.eta_s() == ETA_FLOOR * 100.0
        now[0] += 1.0
        bar.part(0.5)  # half done in 1 s: the pace is measured, the floor still holds
        rest = bar.remaining_cost()
        assert 40.0 < rest <= 50.0
        assert bar.eta_s() == ETA_FLOOR * rest

import json

import pandas as pd
import pytest

from cartpos.core.dynamics import CartParams
from cartpos.infra.io import dumps
from cartpos.report.beyond import beyond_the_paper, controller_factories


def test_controllers_include_the_papers_p():
    f = controller_factories(CartParams(), "euler")
    assert {"P kp=0.2", "P kp=0.1"} <= set(f)
    assert f["P kp=0.2"]()(0.0, 0.0, 0) == 2.0


@pytest.mark.slow
def test_quick_section(tmp_path):
    r = beyond_the_paper(tmp_path, seeds=2, quick=True, engine="reference")
    json.loads(dumps(r))  # JSON-ready
    assert r["deep"] is None and r["quick"]
    assert r["markdown"].startswith("## Beyond the paper")
    assert "| R3 | paper-code | 0.1 | 101 |" in r["markdown"]
    for rel in r["files"]:
        assert (tmp_path / rel).is_file(), rel
    for rel in r["robustness"]["figures"].values():
        assert not rel.startswith("/") and (tmp_path / rel).read_bytes()[:4] == b"\x89PNG"
    shares = {s["agent"]: s for s in r["robustness"]["shares"]}
    assert shares["P kp=0.2"]["share_settled"] == 1.0
    assert shares["R3 tabular seed 0"]["settles_at_nominal"] is True
    assert shares["R3 tabular seed 0"]["share_settled"] < 0.1
    # known values of the code before the R3 agents' maps came from the robustness study's store
    assert shares["R3 tabular seed 0"]["share_settled"] == 1 / 121
    cells = pd.read_csv(tmp_path / "robustness_cells.csv")
    r3 = cells[cells["agent"] == "R3 tabular seed 0"]
    assert len(r3) == 121 and int(r3["settles"].sum()) == 1
    assert r3["final_distance"].iloc[:2].tolist() == [27.109000000000002, 27.489199999999997]
    assert all(0.0 <= s["share_settled"] <= 1.0 for s in r["robustness"]["shares"])

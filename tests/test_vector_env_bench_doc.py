"""docs/benchmarks.md's vector-env table is the one its committed record gives (issue 29)."""

import json
from pathlib import Path

from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "benchmarks" / "vector_env.json"


def _generate():
    return load_script("docs/generate.py", "docs_generate_vec")


def test_benchmarks_page_quotes_the_vector_env_record():
    gen = _generate()
    text = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    start = text.index("<!-- generated: vector-env -->\n") + len("<!-- generated: vector-env -->\n")
    block = text[start:text.index("\n<!-- end generated -->", start)]
    assert block == gen.vector_env_block(RECORD)


def test_the_record_measures_every_case_side_by_side():
    rec = json.loads(RECORD.read_text(encoding="utf-8"))
    for key in ("value", "unit", "command", "commit", "date", "cores", "load_start",
                "load_end"):
        assert key in rec, key
    assert rec["sizes"] == [1, 64, 4096]
    for n in rec["sizes"]:
        here = {(r["env"], r["reward"], r["start"]) for r in rec["rows"] if r["num_envs"] == n}
        cart = "cartpos/CartPositionVel-v0"
        assert {(cart, "built-in", "fixed"), (cart, "built-in", "random x0"),
                (cart, "expression", "fixed"), (cart, "potential", "fixed"),
                ("CartPole-v1", "CartPole's", "CartPole's")} <= here, n
    big = [r for r in rec["rows"] if r["num_envs"] == 4096 and r["mode"] == "native"
           and r["reward"] == "built-in"]
    by = {r["start"]: r["cpu_steps_per_s"] for r in big}
    assert rec["value"] == by["random x0"] / by["fixed"]

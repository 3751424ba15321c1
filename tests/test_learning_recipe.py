"""The learning recipe: docs/learning.md quotes bench_learn's settings and results (issue 21)."""

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_learn  # noqa: E402
import cleanrl_ppo  # noqa: E402

DOC = ROOT / "docs" / "learning.md"
RESULTS = ROOT / "benchmarks" / "bench_learn.json"


def block(name: str) -> str:
    text = DOC.read_text(encoding="utf-8")
    m = re.search(rf"<!-- {name}: [^>]*-->\n(.*?)\n<!-- /{name} -->", text, re.S)
    assert m, name
    return m.group(1)


def test_doc_quotes_the_benchmarked_settings():
    data = json.loads(RESULTS.read_text(encoding="utf-8"))
    assert block("settings") == bench_learn.settings_table(data["recipes"])
    assert block("machine") == bench_learn.machine_line(data)
    assert data["recipes"] == json.loads(json.dumps(bench_learn.RECIPES))


def test_doc_quotes_the_committed_results():
    data = json.loads(RESULTS.read_text(encoding="utf-8"))
    assert data["recipes"] == json.loads(json.dumps(bench_learn.RECIPES))
    summ = bench_learn.summary(data["runs"], data["optimum"])
    assert block("results") == bench_learn.table(summ, data["optimum"])
    assert data["optimum"] == 230.0
    for name, s in summ.items():
        assert len(s["seeds"]) >= 5 and s["steps"] <= 50_176, name


def _literal(value) -> str:
    return "1e-3" if value == 1e-3 else str(value)


@pytest.mark.parametrize("name,skip", [
    ("sb3-dqn", {"gradient_steps"}),  # SB3's defaults
    ("sb3-ppo", {"n_epochs", "gae_lambda", "clip_range", "ent_coef"}),
])
def test_doc_recipe_code_uses_the_recipe_settings(name, skip):
    text = DOC.read_text(encoding="utf-8")
    recipe = bench_learn.RECIPES[name]
    for key, value in recipe["algo"].items():
        if key not in skip and key != "policy_kwargs":
            assert f"{key}={_literal(value)}" in text, (name, key)
    assert "n_envs=8" in text and recipe.get("n_envs", 8) == 8
    if recipe["env"].get("x0_range"):
        lo, hi = recipe["env"]["x0_range"]
        assert f"x0_range=({lo:g}, {hi:g})" in text


@pytest.mark.deep
@pytest.mark.slow
def test_bench_learn_and_cleanrl_run_on_a_tiny_budget(tmp_path, capsys):
    out = tmp_path / "learn.json"
    assert bench_learn.main(["--algos", "sb3-ppo,cleanrl-ppo", "--seeds", "0:1", "--steps",
                             "1024", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r["algo"] for r in data["runs"]] == ["sb3-ppo", "cleanrl-ppo"]
    assert all(0.0 <= r["greedy_return"] <= data["optimum"] for r in data["runs"])
    assert "| sb3-ppo | 1024 | 1 (0-0) |" in capsys.readouterr().out
    assert bench_learn.main(["--algos", "cleanrl-ppo", "--seeds", "1:2", "--steps", "1024",
                             "--out", str(out), "--into"]) == 0  # same recipe: seeds gathered
    data = json.loads(out.read_text())
    assert [(r["algo"], r["seed"]) for r in data["runs"]] == [
        ("sb3-ppo", 0), ("cleanrl-ppo", 0), ("cleanrl-ppo", 1)]
    one = cleanrl_ppo.train(cleanrl_ppo.Args(total_timesteps=512, num_envs=4, num_steps=64))
    two = cleanrl_ppo.train(cleanrl_ppo.Args(total_timesteps=512, num_envs=4, num_steps=64))
    assert one["steps"] == 512 and one["greedy_return"] == two["greedy_return"]


@pytest.mark.deep
@pytest.mark.slow
def test_doc_recipe_snippet_runs_on_a_tiny_budget():
    import torch

    code = re.search(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S).group(1)
    assert code.count("total_timesteps=50_000") == 2
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        scope: dict = {}
        exec(code.replace("50_000", "1024"), scope)
    finally:
        torch.set_num_threads(threads)
    assert scope["dqn"].num_timesteps == scope["ppo"].num_timesteps == 1024


def _part(algos: dict[str, list[float]], parallel: int) -> dict:
    runs = [{"algo": a, "seed": s, "greedy_return": g, "steps": 100, "wall_s": 1.0,
             "load_before": 1.0, "load_after": 2.0}
            for a, gs in algos.items() for s, g in enumerate(gs)]
    return {"optimum": 230.0, "cores": 2, "parallel": parallel, "runs": runs,
            "recipes": {a: {"env": {}, "algo": {"tag": parallel}, "steps": 100} for a in algos}}


def test_merge_replaces_the_algorithms_rerun_and_keeps_the_others():
    old = _part({"sb3-dqn": [1, 2], "sb3-ppo": [230, 230], "cleanrl-ppo": [3, 4]}, 3)
    new = _part({"cleanrl-ppo": [220, 221, 222], "sb3-dqn": [230, 229, 228]}, 2)
    data = bench_learn.merge([old, new])
    assert list(data["recipes"]) == ["sb3-dqn", "sb3-ppo", "cleanrl-ppo"]  # RECIPES order
    assert [r["greedy_return"] for r in data["runs"]] == [230, 229, 228, 230, 230,
                                                          220, 221, 222]
    assert data["recipes"]["sb3-ppo"]["algo"] == {"tag": 3}
    assert data["recipes"]["sb3-dqn"]["algo"] == {"tag": 2}
    assert data["parallel"] == 3 and data["summary"]["sb3-dqn"]["median"] == 229
    with pytest.raises(ValueError, match="different tasks"):
        bench_learn.merge([old, {**new, "optimum": 250.0}])


def test_merge_gathers_the_seeds_of_one_recipe_from_several_files():
    one = _part({"sb3-dqn": [10, 11, 12]}, 2)
    two = _part({"sb3-dqn": [0, 0, 0, 13, 14]}, 2)
    two["runs"] = two["runs"][3:]  # seeds 3 and 4 only
    data = bench_learn.merge([_part({"sb3-dqn": [1] * 5}, 3), two, one])
    assert [(r["seed"], r["greedy_return"]) for r in data["runs"]] == [
        (0, 10), (1, 11), (2, 12), (3, 13), (4, 14)]
    assert data["summary"]["sb3-dqn"]["seeds"] == [0, 1, 2, 3, 4]


PROBES = ROOT / "benchmarks" / "bench_learn_probes.json"


def _stalled(probe: dict, optimum: float) -> str:
    runs = probe["runs"]
    return f"{sum(r['greedy_return'] < 0.5 * optimum for r in runs)} of {len(runs)}"


def test_doc_quotes_the_probes_that_chose_the_settings():
    probes = json.loads(PROBES.read_text(encoding="utf-8"))
    recipes = json.loads(RESULTS.read_text(encoding="utf-8"))["recipes"]
    assert block("probes") == bench_learn.probes_table(probes, recipes)
    best = probes["optimum"]
    by = {(p["algo"], bench_learn.recipe_change(p["algo"], p["recipe"], recipes)): p
          for p in probes["probes"]}
    text = " ".join(DOC.read_text(encoding="utf-8").split())
    # the prose's counts of stalled seeds (below half the optimum) are the probes'
    assert _stalled(by["sb3-dqn", "`train_freq=4`"], best) == "2 of 5"
    assert "two seeds of five in the outer band" in text
    none = by["cleanrl-ppo", "no `ent_coef` (the default)"]
    assert f"without one, {_stalled(none, best)} seeds stalled in the outer band" in text
    assert f"with 0.01, {_stalled(by['cleanrl-ppo', '`ent_coef=0.01`'], best)} still did" in text
    chosen = [p for p in probes["probes"] if p["algo"] == "cleanrl-ppo"
              and p["recipe"] == recipes["cleanrl-ppo"] and len(p["runs"]) == 10]
    assert len(chosen) == 1 and _stalled(chosen[0], best) == "0 of 10"
    assert "with 0.03, none of the 10 seeds probed did" in text


def test_recipe_change_names_what_differs():
    r = bench_learn.RECIPES
    assert bench_learn.recipe_change("sb3-dqn", r["sb3-dqn"], r) == "the benchmarked recipe"
    other = json.loads(json.dumps(r["cleanrl-ppo"]))
    del other["algo"]["ent_coef"]
    other["env"]["v0_range"] = [-1, 1]
    assert bench_learn.recipe_change("cleanrl-ppo", other, r) == (
        "`v0_range=(-1, 1)`, no `ent_coef` (the default)")


def test_cleanrl_defaults_are_the_recipe():
    import dataclasses

    recipe = bench_learn.RECIPES["cleanrl-ppo"]
    defaults = {f.name: f.default for f in dataclasses.fields(cleanrl_ppo.Args)}
    for key, value in {**recipe["algo"], **recipe["env"]}.items():
        assert defaults[key] == value, key
    assert defaults["total_timesteps"] == recipe["steps"]

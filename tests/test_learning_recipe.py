"""The learning recipe: docs/learning.md quotes bench_learn's settings and results (issue 21)."""

import ast
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_learn  # noqa: E402
import cleanrl_ppo  # noqa: E402
from cartpos.errors import CartposError  # noqa: E402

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


def _snippet() -> "ast.Module":
    code = re.search(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S).group(1)
    return ast.parse(code)


def _calls(node, name: str) -> list:
    """The calls of ``name`` (``f`` or ``mod.f``, as written) under ``node``."""
    return [c for c in ast.walk(node) if isinstance(c, ast.Call)
            and ast.unparse(c.func) == name]


def _assigned(tree, name: str):
    """The value assigned to ``name`` in the snippet."""
    (value,) = [n.value for n in ast.walk(tree) if isinstance(n, ast.Assign)
                and [ast.unparse(t) for t in n.targets] == [name]]
    return value


def _kwargs(call) -> dict:
    return {k.arg: ast.literal_eval(k.value) for k in call.keywords if k.arg is not None}


@pytest.mark.parametrize("name,cls,var", [("sb3-dqn", "sb3.DQN", "dqn"),
                                          ("sb3-ppo", "sb3.PPO", "ppo")])
def test_doc_snippet_names_every_setting_of_the_recipe(name, cls, var):
    """The snippet's model, env, vector env and budget are the benchmark's, key for key."""
    tree, recipe = _snippet(), bench_learn.RECIPES[name]
    (model,) = _calls(tree, cls)
    kw = _kwargs(model)
    assert kw.pop("device") == "cpu" and "seed" in kw  # as run_sb3 builds it
    del kw["seed"]
    assert json.loads(json.dumps(kw)) == json.loads(json.dumps(recipe["algo"]))
    env_source = _assigned(tree, ast.unparse(model.args[1]))
    (make,) = _calls(env_source, "gym.make")
    env_kw = _kwargs(make)
    assert {k: v for k, v in recipe["env"].items() if v is not None} == env_kw
    if "n_envs" in recipe:
        assert _calls(env_source, "make_vec_env") and \
            _kwargs(_calls(env_source, "make_vec_env")[0])["n_envs"] == recipe["n_envs"]
    (learn,) = _calls(tree, f"{var}.learn")
    assert _kwargs(learn) == {"total_timesteps": recipe["steps"]}
    assert _kwargs(_calls(tree, "dict")[0]) == bench_learn.TASK
    assert [ast.unparse(c) for c in _calls(tree, "torch.set_num_threads")] == [
        "torch.set_num_threads(1)"]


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
    stalled = sum(r["greedy_return"] < bench_learn.STALLED * optimum for r in runs)
    return f"{stalled} of {len(runs)}"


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
    assert defaults["torch_threads"] == 1  # as the docs say


HELDOUT = ROOT / "benchmarks" / "bench_learn_heldout.json"
FAKE = [230.0, 226.0, 226.0, 222.0, 218.0, 214.0, 210.0, 207.0, 190.0, 50.0]
"""8 of 10 at >= 207 (90% of 230; 207 itself counts), one short (190), one stalled (50)."""


def _held(returns: dict[str, list[float]], first: int = 100) -> dict:
    runs = [{"algo": a, "seed": first + i, "greedy_return": g, "steps": 100, "wall_s": 1.0,
             "load_before": 1.0, "load_after": 2.0}
            for a, gs in returns.items() for i, g in enumerate(gs)]
    return {"optimum": 230.0, "cores": 2, "parallel": 1, "runs": runs,
            "recipes": {a: {"env": {}, "algo": {}, "steps": 100} for a in returns}}


def test_held_out_table_renders_the_clopper_pearson_share_and_the_median_interval():
    from scipy.stats import beta

    # Clopper-Pearson by its beta-quantile definition, not through binomtest
    lo, hi = beta.ppf(0.025, 8, 10 - 8 + 1), beta.ppf(0.975, 8 + 1, 10 - 8)
    assert (round(100 * lo), round(100 * hi)) == (44, 97)
    s = bench_learn.held_out_summary(_held({"sb3-dqn": FAKE}))["sb3-dqn"]
    assert s["share"]["low"] == pytest.approx(lo, abs=1e-12)
    assert s["share"]["high"] == pytest.approx(hi, abs=1e-12)
    # the median of 10 values has the order-statistic interval [x(2), x(9)]:
    # P(Binomial(10, 1/2) <= 1) = 11/1024 <= 0.025 < P(<= 2) = 56/1024
    srt = sorted(FAKE)
    assert (s["median"]["value"], s["median"]["low"], s["median"]["high"]) == (
        216.0, srt[1], srt[8])
    assert s["stalled"] == [(109, 50.0)] and s["short"] == [(108, 190.0)] and s["holds"]
    text = bench_learn.held_out_table(_held({"sb3-dqn": FAKE, "sb3-ppo": sorted(FAKE)[:7]}))
    rows = [r for r in text.splitlines() if r.startswith("| sb3")]
    assert rows[0] == ("| sb3-dqn | 10 (100-109) | 8/10 | 80% [44%, 97%] | 216 [190, 226] | "
                       "109: 50 | 108: 190 | yes |")
    # 5 of 7: [beta.ppf(0.025, 5, 3), beta.ppf(0.975, 6, 2)] = [0.290, 0.963]; the median's
    # interval of 7 values is [x(1), x(7)] (P(Binomial(7, 1/2) = 0) = 1/128, P(<= 1) = 8/128)
    assert rows[1].startswith("| sb3-ppo | 7 (100-106) | 5/7 | 71% [29%, 96%] | 210 [50, 222] |")
    assert rows[1].endswith("| 100: 50 | 101: 190 | no |")
    assert ("- **sb3-dqn** reaches 90% of the optimum on 8 of its 10 held-out seeds (80%, 95% "
            "interval 44% to 97%): it holds the bar of 80% of seeds on these seeds; seed 109 "
            "stalled (return 50).") in text
    assert ("- **sb3-ppo** reaches 90% of the optimum on 5 of its 7 held-out seeds (71%, 95% "
            "interval 29% to 96%): it does not hold the bar of 80% of seeds; seed 100") in text
    assert "lower ends 29% to 44%" in text
    low = bench_learn.held_out_table(_held({"sb3-dqn": [50.0] * 8 + [230.0] * 2}))
    assert "(20%, 95% interval 3% to 56%): it does not hold the bar of 80%, and even the " \
        "interval's upper end is below it; seed 100 stalled (return 50); seed 101" in low
    assert bench_learn.held_out_line(_held({"sb3-dqn": FAKE, "sb3-ppo": [50.0] * 10})) == (
        "On the held-out seeds 100 to 109 (fixed before the run; no committed run used them), "
        "sb3-dqn reaches 90% of the optimum on at least 80% of them (8 of 10); sb3-ppo does not "
        "(0 of 10).")
    near = bench_learn.held_out_table(_held({"sb3-dqn": [206.0, 206.5, 205.9, 230.0]}))
    assert "Of its seeds short of 207, 2 ended within one point of it (seeds 100, 101)." in near
    few = bench_learn.held_out_table(_held({"sb3-dqn": FAKE[:3]}))
    assert "[no 95% interval below 6 seeds]" in few and "no seed stalled" in few


def test_held_out_seeds_must_be_new_and_complete():
    data = _held({"sb3-dqn": FAKE, "sb3-ppo": FAKE})
    marked = bench_learn.mark_held_out(data, list(range(100, 110)), {0, 1, 2}, note="by me")
    assert marked["held_out"]["seeds"] == list(range(100, 110))
    assert marked["held_out"]["chosen"] == "before the run"
    assert bench_learn.held_out_table(marked).startswith(
        "Seeds 100 to 109, 10 per recipe, fixed before the run (by me). A run reaches the "
        "target at a greedy return of at least 207 (90% of the optimum, 230); it stalled if "
        "its return is below 115 (50% of it).")
    with pytest.raises(CartposError, match=r"held-out seeds \[100, 105\] were run before"):
        bench_learn.mark_held_out(data, list(range(100, 110)), {100, 105, 3})
    data["runs"] = [r for r in data["runs"] if (r["algo"], r["seed"]) != ("sb3-ppo", 104)]
    with pytest.raises(CartposError, match=r"sb3-ppo ran seeds .*103, 105.*, not the held-out"):
        bench_learn.mark_held_out(data, list(range(100, 110)), set())
    assert {0, 4, 9, 14} <= bench_learn.earlier_seeds()


def test_a_run_in_progress_judges_only_the_recipes_done():
    data = _held({"cleanrl-ppo": FAKE, "sb3-ppo": [226.0, 50.0], "sb3-dqn": []})
    seeds = list(range(100, 110))
    with pytest.raises(CartposError, match=r"sb3-ppo ran seeds \[100, 101\], not the held-out"):
        bench_learn.mark_held_out(data, seeds, set())  # a finished run must be complete
    marked = bench_learn.mark_held_out(data, seeds, set(), in_progress=True)
    assert marked["held_out"]["pending"] == {"sb3-ppo": [100, 101], "sb3-dqn": []}
    assert list(bench_learn.held_out_summary(marked)) == ["cleanrl-ppo"]
    text = bench_learn.held_out_table(marked)
    assert [r.split(" | ")[0] for r in text.splitlines() if r.startswith("| ")][1:] == [
        "| cleanrl-ppo"]
    assert ("- **sb3-ppo**: not judged, the record was cut while the run was still going "
            "(2 of 10 seeds; seeds run so far: 100: 226, 101: 50).") in text
    assert "- **sb3-dqn**: not judged" in text and "no seed run yet" in text
    assert bench_learn.held_out_line(marked).endswith(
        "cleanrl-ppo reaches 90% of the optimum on at least 80% of them (8 of 10); sb3-ppo and "
        "sb3-dqn: not yet judged (the run was still going when its record was cut).")
    skipped = _held({"sb3-ppo": [226.0, 50.0]})
    skipped["runs"][1]["seed"] = 102  # seed 101 missing: not the run's order, refused
    with pytest.raises(CartposError, match=r"sb3-ppo ran seeds \[100, 102\]"):
        bench_learn.mark_held_out(skipped, seeds, set(), in_progress=True)


def test_a_finished_run_is_recorded_held_out_by_merge(tmp_path):
    run, out = tmp_path / "run.json", tmp_path / "held.json"
    run.write_text(json.dumps(_held({"sb3-dqn": FAKE[:2], "sb3-ppo": FAKE[2:4]})))
    assert bench_learn.main(["--seeds", "100:102", "--held-out", "--merge", str(run),
                             "--out", str(out), "--note", "n"]) == 0
    data = json.loads(out.read_text())
    assert data["held_out"]["pending"] == {} and data["held_out"]["seeds"] == [100, 101]
    assert [r["greedy_return"] for r in data["runs"]] == FAKE[:4]
    assert bench_learn.main(["--seeds", "100:103", "--held-out", "--merge", str(run),
                             "--out", str(out)]) == 2  # seed 102 missing: refused


def test_held_out_run_refuses_used_seeds_before_any_work(tmp_path, capsys):
    out = tmp_path / "h.json"
    assert bench_learn.main(["--seeds", "3:12", "--held-out", "--out", str(out)]) == 2
    assert "held-out seeds [3, 4, 5, 6, 7, 8, 9, 10, 11] were run before" in \
        capsys.readouterr().err
    assert bench_learn.main(["--seeds", "5", "--out", str(out)]) == 2
    assert "--seeds must be A:B with 0 <= A < B, got '5'" in capsys.readouterr().err
    assert bench_learn.main(["--seeds", "200:201", "--held-out"]) == 2
    assert not out.exists()


@pytest.mark.deep
@pytest.mark.slow
def test_a_run_replaces_its_out_unless_into_is_given(tmp_path, monkeypatch):
    def fake_run(name, recipe, seed, steps):
        return {"algo": name, "seed": seed, "greedy_return": 200.0 + seed, "steps": steps,
                "wall_s": 0.0, "load_before": 0.0, "load_after": 0.0}

    monkeypatch.setattr(bench_learn, "run_one", fake_run)
    monkeypatch.setattr(bench_learn, "optimum", lambda: 230.0)
    out = tmp_path / "r.json"

    def seeds_of() -> list:
        return [(r["algo"], r["seed"]) for r in json.loads(out.read_text())["runs"]]

    assert bench_learn.main(["--algos", "sb3-dqn", "--seeds", "0:2", "--out", str(out)]) == 0
    assert bench_learn.main(["--algos", "sb3-ppo", "--seeds", "3:4", "--out", str(out)]) == 0
    assert seeds_of() == [("sb3-ppo", 3)]  # no --into: the file is the new run alone
    assert bench_learn.main(["--algos", "sb3-dqn", "--seeds", "0:1", "--out", str(out),
                             "--into"]) == 0
    assert seeds_of() == [("sb3-dqn", 0), ("sb3-ppo", 3)]
    assert bench_learn.main(["--algos", "sb3-dqn", "--seeds", "200:202", "--held-out",
                             "--note", "fixed first", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert seeds_of() == [("sb3-dqn", 200), ("sb3-dqn", 201)]
    assert data["held_out"]["seeds"] == [200, 201] and data["held_out"]["note"] == "fixed first"
    log = tmp_path / "run.log"
    log.write_text("cores 2, load average (1.0, 1.0, 1.0)\n" + "\n".join(
        json.dumps(fake_run("sb3-ppo", {}, seed, 100)) for seed in (300, 301)) + "\n| table\n")
    assert bench_learn.main(["--algos", "sb3-ppo,sb3-dqn", "--seeds", "300:303", "--held-out",
                             "--from-log", str(log), "--parallel", "2", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["held_out"]["pending"] == {"sb3-ppo": [300, 301], "sb3-dqn": []}
    assert data["parallel"] == 2 and data["cores"] == 2 and len(data["runs"]) == 2
    assert data["recipes"] == json.loads(json.dumps(
        {n: bench_learn.RECIPES[n] for n in ("sb3-ppo", "sb3-dqn")}))
    done = tmp_path / "dqn.json"  # a finished part beside the log of a part still going
    assert bench_learn.main(["--algos", "sb3-dqn", "--seeds", "300:303", "--out",
                             str(done)]) == 0
    assert bench_learn.main(["--algos", "sb3-ppo,sb3-dqn", "--seeds", "300:303", "--held-out",
                             "--from-log", str(done), str(log), "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["held_out"]["pending"] == {"sb3-ppo": [300, 301]}
    assert [(r["algo"], r["seed"]) for r in data["runs"]] == [
        ("sb3-dqn", 300), ("sb3-dqn", 301), ("sb3-dqn", 302), ("sb3-ppo", 300), ("sb3-ppo", 301)]
    assert data["source"] == "2 files of a run still going (5 runs so far)"
    changed = json.loads(done.read_text())
    changed["recipes"]["sb3-dqn"]["algo"]["gamma"] = 0.5
    done.write_text(json.dumps(changed))
    assert bench_learn.main(["--algos", "sb3-ppo,sb3-dqn", "--seeds", "300:303", "--held-out",
                             "--from-log", str(done), str(log), "--out", str(out)]) == 2
    assert bench_learn.main(["--algos", "sb3-dqn", "--seeds", "300:303", "--held-out",
                             "--from-log", str(log), "--out", str(out)]) == 2  # ran sb3-ppo


def test_doc_quotes_the_held_out_record():
    held = json.loads(HELDOUT.read_text(encoding="utf-8"))
    assert held["recipes"] == json.loads(json.dumps(bench_learn.RECIPES))  # unchanged recipes
    seeds = held["held_out"]["seeds"]
    assert len(seeds) >= 10 and not set(seeds) & bench_learn.earlier_seeds()
    pending = held["held_out"].get("pending", {})  # a record cut from a run still going
    for name in bench_learn.RECIPES:
        got = [r["seed"] for r in held["runs"] if r["algo"] == name]
        assert got == pending.get(name, seeds) == seeds[:len(got)], name
    assert len(pending) < len(bench_learn.RECIPES)  # at least one recipe judged
    assert block("heldout") == bench_learn.held_out_table(held)
    assert block("heldout-line") == bench_learn.held_out_line(held)
    assert block("heldout-machine") == bench_learn.machine_line(held)

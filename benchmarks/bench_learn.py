"""Do agents learn the cart out of the box? SB3 DQN, SB3 PPO and a CleanRL-style PPO.

Run ``python benchmarks/bench_learn.py [--algos A,B] [--seeds 0:5] [--steps 50000]
[--set NAME.KEY=VALUE ...] [--out FILE.json [--into]]`` (``--into`` keeps the rows of the
algorithms not run in an existing ``--out``). Each algorithm trains with the recipe of
``docs/learning.md`` (:data:`RECIPES`) on ``cartpos/CartPositionVel-v0`` (R3, ``euler``,
position-velocity, float32) with :mod:`cartpos.envs.wrappers`' observation scaling, one run per
seed, torch on one thread; the score of a run is the return of its greedy (deterministic)
policy over one episode from the paper's start (rest at 0 m), the task whose proven optimum
``cartpos optimal`` gives (230 for R3 under ``euler``). Per algorithm it prints the median
return with a 95% bootstrap interval (:func:`cartpos.analysis.stats.summarize`), the share of the
optimum, how many seeds reach 90% of it, and the wall time per run beside the machine's
cores and load average (measured before and after each run).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

HERE = Path(__file__).resolve().parent

RECIPES: dict[str, dict[str, Any]] = {
    "sb3-dqn": {
        "env": {"x0_range": None},
        "algo": {"gamma": 0.9, "learning_rate": 1e-3, "buffer_size": 50_000,
                 "learning_starts": 1000, "batch_size": 64, "train_freq": 1,
                 "gradient_steps": 1, "target_update_interval": 250,
                 "exploration_fraction": 0.2, "exploration_final_eps": 0.02,
                 "policy_kwargs": {"net_arch": [64, 64]}},
        "steps": 50_000,
    },
    "sb3-ppo": {
        "env": {"x0_range": (-10.0, 20.0)},
        "n_envs": 8,
        "algo": {"gamma": 0.8, "learning_rate": 1e-3, "n_steps": 128, "batch_size": 256,
                 "n_epochs": 10, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
                 "policy_kwargs": {"net_arch": [64, 64]}},
        "steps": 50_000,
    },
    "cleanrl-ppo": {
        "env": {"x0_range": (-10.0, 20.0)},
        "algo": {"gamma": 0.8, "learning_rate": 1e-3, "anneal_lr": False, "clip_vloss": False,
                 "ent_coef": 0.03, "num_envs": 8, "num_steps": 128, "num_minibatches": 4,
                 "update_epochs": 10},
        "steps": 50_000,
    },
}
"""The recipe of each algorithm: environment arguments (beyond R3, ``euler``), the
algorithm's settings (everything not named is the library's default) and the budget."""

TASK = {"reward": "sparse", "integrator": "euler"}
PROBES = HERE / "bench_learn_probes.json"
"""Runs outside the benchmark that chose its settings (``docs/learning.md`` quotes them)."""


def optimum() -> float:
    """The proven best R3 return of the evaluation task (``cartpos optimal``)."""
    from cartpos.control.optimal.best import best_total_reward
    from cartpos.core.dynamics import CartParams

    return float(best_total_reward(CartParams(), "euler", "sparse").value)


def _env(env_kwargs: dict, seed: int | None = None):
    from cartpos.envs.env import ENV_VEL_ID
    from cartpos.envs.wrappers import ScaleObservation

    kw = {k: v for k, v in env_kwargs.items() if v is not None}
    return ScaleObservation(gym.make(ENV_VEL_ID, **TASK, **kw))


def greedy_return(predict) -> float:
    """Return of ``predict(obs) -> action`` over one episode from rest at 0 (paper start)."""
    env = _env({})
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        obs, r, term, trunc, _ = env.step(predict(obs))
        total += float(r)
        done = term or trunc
    return total


def run_sb3(name: str, recipe: dict, seed: int, steps: int) -> dict:
    """Train SB3's DQN or PPO on the recipe; the greedy return and the steps trained."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.env_util import make_vec_env

    if name == "sb3-dqn":
        model = sb3.DQN("MlpPolicy", _env(recipe["env"]), seed=seed, device="cpu",
                        verbose=0, **recipe["algo"])
    else:
        venv = make_vec_env(lambda: _env(recipe["env"]), n_envs=recipe["n_envs"], seed=seed)
        model = sb3.PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0,
                        **recipe["algo"])
    model.learn(total_timesteps=steps)
    g = greedy_return(lambda o: int(model.predict(o, deterministic=True)[0]))
    return {"greedy_return": g, "steps": int(model.num_timesteps)}


def run_cleanrl(recipe: dict, seed: int, steps: int) -> dict:
    """Train the CleanRL-style PPO of ``benchmarks/cleanrl_ppo.py`` on the recipe."""
    sys.path.insert(0, str(HERE))
    import cleanrl_ppo

    args = cleanrl_ppo.Args(seed=seed, total_timesteps=steps, **recipe["algo"], **recipe["env"])
    out = cleanrl_ppo.train(args)
    return {"greedy_return": out["greedy_return"], "steps": out["steps"]}


def run_one(name: str, recipe: dict, seed: int, steps: int) -> dict:
    """One run: its greedy return, steps, wall time and the load before and after."""
    import torch

    torch.set_num_threads(1)
    load0, t0 = os.getloadavg()[0], time.perf_counter()
    if name == "cleanrl-ppo":
        out = run_cleanrl(recipe, seed, steps)
    else:
        out = run_sb3(name, recipe, seed, steps)
    return {"algo": name, "seed": seed, **out, "wall_s": time.perf_counter() - t0,
            "load_before": load0, "load_after": os.getloadavg()[0]}


def summary(rows: list[dict], best: float) -> dict:
    """Per-algorithm median return with a 95% bootstrap interval, share of the optimum."""
    from cartpos.analysis.stats import summarize

    out = {}
    for name in dict.fromkeys(r["algo"] for r in rows):
        mine = [r for r in rows if r["algo"] == name]
        g = np.array([r["greedy_return"] for r in mine])
        s = summarize(g)
        loads = [r["load_before"] for r in mine] + [r["load_after"] for r in mine]
        out[name] = {**s, "share_of_optimum": s["median"] / best,
                     "seeds_at_90pct": int((g >= 0.9 * best).sum()),
                     "seeds": [r["seed"] for r in mine], "steps": mine[0]["steps"],
                     "wall_s_median": float(np.median([r["wall_s"] for r in mine])),
                     "load_min": min(loads), "load_max": max(loads)}
    return out


def table(summ: dict, best: float) -> str:
    """The summary as a Markdown table."""
    lines = ["| algorithm | steps | seeds | median return [95% CI] | share of optimum | "
             "seeds >= 90% | wall time per run (load) |",
             "|---|---|---|---|---|---|---|"]
    for name, s in summ.items():
        seeds = s["seeds"]
        lines.append(
            f"| {name} | {s['steps']} | {len(seeds)} ({seeds[0]}-{seeds[-1]}) | "
            f"{s['median']:.0f} [{s['ci_low']:.0f}, {s['ci_high']:.0f}] | "
            f"{100 * s['share_of_optimum']:.1f}% of {best:.0f} | "
            f"{s['seeds_at_90pct']}/{len(seeds)} | {s['wall_s_median']:.0f} s "
            f"(load {s['load_min']:.1f}-{s['load_max']:.1f}) |")
    hit = [n for n, s in summ.items() if s["median"] >= 0.9 * best]
    miss = [n for n in summ if n not in hit]
    lines.append("")
    lines.append(f"Median return at or above 90% of the optimum ({0.9 * best:g}): "
                 f"{', '.join(hit) or 'none'}; below it: {', '.join(miss) or 'none'}.")
    return "\n".join(lines)


def settings_table(recipes: dict) -> str:
    """The recipes as a Markdown table: environment arguments, settings, budget."""
    lines = ["| algorithm | environment (beyond R3, euler) | settings (others: the library's "
             "defaults) | budget |", "|---|---|---|---|"]
    for name, r in recipes.items():
        env = ", ".join(f"`{k}={tuple(v) if isinstance(v, list) else v}`"
                        for k, v in r["env"].items() if v is not None) or "fixed start (rest at 0)"
        algo = dict(r["algo"])
        if "n_envs" in r:
            algo = {"n_envs": r["n_envs"], **algo}
        settings = ", ".join(f"`{k}={v}`" for k, v in algo.items())
        lines.append(f"| {name} | {env} | {settings} | {r['steps']} steps |")
    return "\n".join(lines)


def machine_line(data: dict) -> str:
    """One line naming the machine and the load of a results file."""
    loads = [r[k] for r in data["runs"] for k in ("load_before", "load_after")]
    return (f"Measured on {data['cores']} cores shared with other work (load average "
            f"{min(loads):.1f} to {max(loads):.1f}, sampled before and after each run), "
            f"torch {data.get('torch', '?')}, stable-baselines3 {data.get('sb3', '?')}, "
            f"one torch thread per run, up to {data.get('parallel', 1)} runs at a time.")


def recipe_change(name: str, recipe: dict, benchmarked: dict) -> str:
    """How ``recipe`` differs from the benchmarked recipe of ``name`` (Markdown)."""
    diff = []
    for part in ("env", "algo"):
        mine, theirs = recipe.get(part, {}), benchmarked[name].get(part, {})
        for k in dict.fromkeys([*theirs, *mine]):
            if json.dumps(mine.get(k)) != json.dumps(theirs.get(k)):
                v = mine.get(k)
                diff.append(f"`{k}={tuple(v) if isinstance(v, list) else v}`"
                            if k in mine else f"no `{k}` (the default)")
    if recipe.get("steps") != benchmarked[name]["steps"]:
        diff.append(f"{recipe.get('steps')} steps")
    return ", ".join(diff) or "the benchmarked recipe"


def probes_table(probes: dict, benchmarked: dict) -> str:
    """The probes (runs outside the benchmark) as a Markdown table, beside the recipe."""
    best = probes["optimum"]
    lines = ["| algorithm | settings, beside the benchmarked recipe | where | greedy return "
             "by seed | seeds >= 90% |", "|---|---|---|---|---|"]
    for pr in probes["probes"]:
        g = [(r["seed"], r["greedy_return"]) for r in pr["runs"]]
        hit = sum(v >= 0.9 * best for _, v in g)
        lines.append(f"| {pr['algo']} | {recipe_change(pr['algo'], pr['recipe'], benchmarked)}"
                     f" | {pr['where']} | {', '.join(f'{s}: {v:.0f}' for s, v in g)} | "
                     f"{hit}/{len(g)} |")
    return "\n".join(lines)


def fill_doc(doc: Path, data: dict) -> str:
    """``doc`` with its settings, results and machine blocks rebuilt from ``data``."""
    import re

    text = doc.read_text(encoding="utf-8")
    blocks = {"settings": settings_table(data["recipes"]),
              "results": table(summary(data["runs"], data["optimum"]), data["optimum"]),
              "machine": machine_line(data)}
    if PROBES.exists():
        blocks["probes"] = probes_table(json.loads(PROBES.read_text(encoding="utf-8")),
                                        data["recipes"])
    for name, body in blocks.items():
        text = re.sub(rf"(<!-- {name}: [^>]*-->\n).*?(\n<!-- /{name} -->)",
                      lambda m, body=body: m.group(1) + body + m.group(2), text, flags=re.S)
    return text


def _same(a: Any, b: Any) -> bool:
    """Equal as JSON (a range read back from a file is a list, a fresh one a tuple)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def merge(parts: list[dict]) -> dict:
    """One results file from ``parts``: the last recipe of each algorithm, and its runs.

    An algorithm's recipe is that of the last part that ran it; its runs are gathered, by
    seed, from every part that ran it with that same recipe (a later part's seed replaces an
    earlier's), so a rerun with a changed recipe replaces the algorithm's old rows whole and
    the rows of the algorithms not rerun are kept. The algorithms keep the order of
    :data:`RECIPES`; ``parallel`` is the most runs any part had at a time.
    """
    if len({p["optimum"] for p in parts}) != 1 or len({p["cores"] for p in parts}) != 1:
        raise ValueError("cannot merge results of different tasks or machines")
    recipes: dict[str, dict] = {}
    for part in parts:
        recipes.update(part["recipes"])
    order = sorted(recipes, key=lambda n: list(RECIPES).index(n) if n in RECIPES else len(RECIPES))
    rows = []
    for name in order:
        by_seed: dict[int, dict] = {}
        for part in parts:
            if _same(part["recipes"].get(name), recipes[name]):
                by_seed.update({r["seed"]: r for r in part["runs"] if r["algo"] == name})
        rows.extend(by_seed[seed] for seed in sorted(by_seed))
    last = parts[-1]
    data = {"optimum": last["optimum"], "recipes": {n: recipes[n] for n in order},
            "runs": rows, "cores": last["cores"], "torch": last.get("torch", "?"),
            "sb3": last.get("sb3", "?"), "parallel": max(p.get("parallel", 1) for p in parts)}
    data["summary"] = summary(rows, data["optimum"])
    return data


def _value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--algos", default=",".join(RECIPES),
                        help=f"comma list of {', '.join(RECIPES)}")
    parser.add_argument("--seeds", default="0:5", help="A:B, seeds A..B-1 (0:5)")
    parser.add_argument("--steps", type=int, default=None,
                        help="budget in env steps (default: each recipe's)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME.KEY=VALUE",
                        help="override a recipe setting, e.g. sb3-ppo.algo.ent_coef=0.01")
    parser.add_argument("--out", type=Path, default=None, help="write the runs as JSON here")
    parser.add_argument("--parallel", type=int, default=1,
                        help="how many benchmark processes ran at once (recorded; default 1)")
    parser.add_argument("--merge", type=Path, nargs="+", default=None, metavar="JSON",
                        help="merge these results files into --out instead of running "
                             "(an algorithm rerun with a changed recipe replaces its rows)")
    parser.add_argument("--into", action="store_true",
                        help="merge the new runs into an existing --out: the algorithms run "
                             "replace theirs, the other algorithms' rows are kept")
    parser.add_argument("--doc", type=Path, default=None, metavar="MD",
                        help="rebuild this page's settings/results/machine blocks from --out")
    args = parser.parse_args(argv)
    import cartpos  # noqa: F401  (registers the environments)
    from cartpos.infra.io import write_json

    if args.merge:
        data = merge([json.loads(p.read_text(encoding="utf-8")) for p in args.merge])
        write_json(args.out, data)
        print(table(data["summary"], data["optimum"]))
    if args.doc is not None:
        data = json.loads(args.out.read_text(encoding="utf-8"))
        from cartpos.infra.io import write_text

        write_text(args.doc, fill_doc(args.doc, data))
    if args.merge or args.doc is not None:
        return 0
    recipes = json.loads(json.dumps(RECIPES))
    for item in args.set:
        path, _, value = item.partition("=")
        *keys, last = path.split(".")
        node = recipes
        for k in keys:
            node = node[k]
        node[last] = _value(value)
    for r in recipes.values():  # JSON turned the ranges into lists
        r["env"] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in r["env"].items()}
    lo, hi = (int(p) for p in args.seeds.split(":"))
    names = args.algos.split(",")
    print(f"cores {os.cpu_count()}, load average {os.getloadavg()}", flush=True)
    best = optimum()
    rows = []
    for name in names:
        for seed in range(lo, hi):
            steps = args.steps or recipes[name]["steps"]
            row = run_one(name, recipes[name], seed, steps)
            rows.append(row)
            print(json.dumps(row), flush=True)
    summ = summary(rows, best)
    print(table(summ, best))
    if args.out is not None:
        import stable_baselines3
        import torch

        data = {"optimum": best, "recipes": {n: recipes[n] for n in names}, "runs": rows,
                "summary": summ, "cores": os.cpu_count(), "torch": torch.__version__,
                "sb3": stable_baselines3.__version__, "parallel": args.parallel}
        if args.into is not None and args.out.exists():
            data = merge([json.loads(args.out.read_text(encoding="utf-8")), data])
            print(table(data["summary"], data["optimum"]))
        write_json(args.out, data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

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

A held-out rerun (``--seeds A:B --held-out``: seeds fixed before the run and used by no earlier
run of the recipes) is recorded as such; ``--doc`` renders its table (:func:`held_out_table`): per
recipe the share of seeds at 90% of the optimum with its Clopper-Pearson interval, the median
return with its order-statistic interval, and the seeds that stalled.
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

from cartpos.errors import CartposError, ParameterError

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
BENCHMARK = HERE / "bench_learn.json"
"""The benchmark's own runs (its table in ``docs/learning.md``)."""
PROBES = HERE / "bench_learn_probes.json"
"""Runs outside the benchmark that chose its settings (``docs/learning.md`` quotes them)."""
HELDOUT = HERE / "bench_learn_heldout.json"
"""The held-out rerun: the recipes on seeds fixed before it ran (``--held-out``)."""

AT = 0.9
"""A run reaches the target at this share of the optimum (its greedy return, >=)."""
STALLED = 0.5
"""A run below this share of the optimum stalled (in the reward's outer band, 1 point a step)."""
BAR = 0.8
"""A recipe holds when at least this share of its held-out seeds reach :data:`AT`."""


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
                     "seeds_at_90pct": int((g >= AT * best).sum()),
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
    hit = [n for n, s in summ.items() if s["median"] >= AT * best]
    miss = [n for n in summ if n not in hit]
    lines.append("")
    lines.append(f"Median return at or above 90% of the optimum ({AT * best:g}): "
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
        hit = sum(v >= AT * best for _, v in g)
        lines.append(f"| {pr['algo']} | {recipe_change(pr['algo'], pr['recipe'], benchmarked)}"
                     f" | {pr['where']} | {', '.join(f'{s}: {v:.0f}' for s, v in g)} | "
                     f"{hit}/{len(g)} |")
    return "\n".join(lines)


def seeds_used(*records: dict) -> set[int]:
    """Every seed the runs of ``records`` used (results files, and probes files' probes)."""
    used: set[int] = set()
    for record in records:
        for part in [record, *record.get("probes", [])]:
            used.update(int(r["seed"]) for r in part.get("runs", []))
    return used


def earlier_seeds() -> set[int]:
    """The seeds of the committed benchmark (:data:`BENCHMARK`) and probes (:data:`PROBES`)."""
    return seeds_used(*(json.loads(p.read_text(encoding="utf-8"))
                        for p in (BENCHMARK, PROBES) if p.exists()))


def check_held_out(seeds: list[int], used: set[int]) -> None:
    """Refuse held-out ``seeds`` that are empty or that an earlier run (``used``) ran.

    Raises
    ------
    cartpos.errors.ParameterError
        Naming the seeds already used.
    """
    if not seeds:
        raise ParameterError("held-out seeds: none given")
    again = sorted(set(seeds) & used)
    if again:
        raise ParameterError(f"held-out seeds {again} were run before (benchmarks/"
                             f"{BENCHMARK.name} or {PROBES.name}); choose unused seeds")


def mark_held_out(data: dict, seeds: list[int], used: set[int], note: str = "",
                  in_progress: bool = False) -> dict:
    """``data`` recorded as a held-out rerun on ``seeds``, fixed before it ran.

    Every algorithm of ``data`` must have run exactly ``seeds`` (no seed dropped or added
    after the fact), none of which an earlier run of the recipes used (``used``). With
    ``in_progress`` (a record cut from the log of a run still going) an algorithm may have
    run only the first seeds so far, in the run's order; it is recorded as ``pending`` and
    judged by no table until it has run them all.

    Raises
    ------
    cartpos.errors.ParameterError
        A seed used before, or an algorithm whose seeds are not ``seeds`` (with
        ``in_progress``: not their beginning).
    """
    check_held_out(seeds, used)
    pending = {}
    for name in data["recipes"]:
        got = [r["seed"] for r in data["runs"] if r["algo"] == name]
        if got == list(seeds):
            continue
        if not (in_progress and got == list(seeds)[:len(got)]):
            raise ParameterError(f"{name} ran seeds {got}, not the held-out seeds "
                                 f"{list(seeds)}")
        pending[name] = got
    return {**data, "held_out": {
        "seeds": list(seeds), "chosen": "before the run",
        "unused_by": [f"benchmarks/{BENCHMARK.name}", f"benchmarks/{PROBES.name}"],
        "note": note, "pending": pending}}


def record_from_log(log: Path, names: list[str], parallel: int = 1) -> dict:
    """The record of a run still going, from its printed lines (one JSON run a line).

    The log names the cores; the recipes are :data:`RECIPES` (the log does not repeat them:
    the caller vouches that the run is of this file's recipes) and the library versions
    those installed here. ``names`` are the algorithms the run was started with, ``parallel``
    its ``--parallel``.
    """
    import stable_baselines3
    import torch

    runs, cores = [], None
    for line in log.read_text(encoding="utf-8").splitlines():
        if line.startswith("{"):
            runs.append(json.loads(line))
        elif line.startswith("cores "):
            cores = int(line.split()[1].rstrip(","))
    unknown = sorted({r["algo"] for r in runs} - set(names))
    if cores is None or unknown:
        raise ParameterError(f"{log} is not the log of a run of {names}: "
                             f"{'no cores line' if cores is None else f'it ran {unknown}'}")
    recipes = json.loads(json.dumps({n: RECIPES[n] for n in names}))
    return {"optimum": optimum(), "recipes": recipes, "runs": runs, "cores": cores,
            "torch": torch.__version__, "sb3": stable_baselines3.__version__,
            "parallel": parallel,
            "source": f"the log of a run still going ({len(runs)} runs so far)"}


def held_out_summary(data: dict) -> dict[str, dict]:
    """Per algorithm of a held-out record: its seeds at :data:`AT`, median, stalled seeds.

    ``share``: the share of seeds whose greedy return reaches ``AT`` times the optimum, with
    the Clopper-Pearson 95% interval (:func:`cartpos.analysis.stats.binomial_share`);
    ``median``: the median return with the order-statistic 95% interval
    (:func:`cartpos.analysis.stats.binomial_median`); ``stalled``: ``(seed, return)`` below
    ``STALLED`` times the optimum; ``short``: the others below ``AT``; ``holds``: the share
    is at least :data:`BAR`. The algorithms still ``pending`` are left out.
    """
    from cartpos.analysis.stats import binomial_median, binomial_share

    best = data["optimum"]
    pending = data.get("held_out", {}).get("pending", {})
    out = {}
    names = sorted(data["recipes"], key=lambda n: list(RECIPES).index(n) if n in RECIPES
                   else len(RECIPES))  # RECIPES' order (a file's keys are sorted)
    for name in (n for n in names if n not in pending):
        runs = sorted((r for r in data["runs"] if r["algo"] == name), key=lambda r: r["seed"])
        g = np.array([r["greedy_return"] for r in runs], dtype=float)
        share = binomial_share(g >= AT * best)
        out[name] = {
            "seeds": [r["seed"] for r in runs], "at": int((g >= AT * best).sum()),
            "share": share.to_dict(), "median": binomial_median(g).to_dict(),
            "stalled": [(r["seed"], r["greedy_return"]) for r in runs
                        if r["greedy_return"] < STALLED * best],
            "short": [(r["seed"], r["greedy_return"]) for r in runs
                      if STALLED * best <= r["greedy_return"] < AT * best],
            "holds": share.value is not None and share.value >= BAR}
    return out


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def _seed_span(seeds: list[int]) -> str:
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _by_seed(pairs: list) -> str:
    return ", ".join(f"{s}: {g:.0f}" for s, g in pairs) or "none"


def held_out_table(data: dict) -> str:
    """The held-out record as a Markdown table, then one sentence per recipe on the bar."""
    best = data["optimum"]
    summ = held_out_summary(data)
    lines = []
    if "held_out" in data:
        held = data["held_out"]
        note = f" ({held['note']})" if held.get("note") else ""
        lines += [f"Seeds {_seed_span(held['seeds']).replace('-', ' to ')}, "
                  f"{len(held['seeds'])} per recipe, fixed {held['chosen']}{note}. A run "
                  f"reaches the target at a greedy return of at least {AT * best:g} "
                  f"({_pct(AT)} of the optimum, {best:g}); it stalled if its return is below "
                  f"{STALLED * best:g} ({_pct(STALLED)} of it). The intervals are 95%: "
                  "Clopper-Pearson's for the share (`cartpos.analysis.stats.binomial_share`), "
                  "the order-statistic "
                  "interval for the median (`binomial_median`)." +
                  (f" This record was cut from {data['source']}." if "source" in data else ""),
                  ""]
    header = [f"| algorithm | held-out seeds | seeds >= {_pct(AT)} of {best:g} "
              f"(>= {AT * best:g}) | share [95% Clopper-Pearson] | median return [95% "
              f"order-statistic] | stalled (< {STALLED * best:g}), seed: return | other seeds "
              f"below {AT * best:g} | holds (>= {_pct(BAR)} of seeds) |",
              "|---|---|---|---|---|---|---|---|"]
    lines += header if summ else []
    for name, s in summ.items():
        sh, med = s["share"], s["median"]
        mci = (f"[{med['low']:.0f}, {med['high']:.0f}]" if med["low"] is not None
               else "[no 95% interval below 6 seeds]")
        lines.append(
            f"| {name} | {len(s['seeds'])} ({_seed_span(s['seeds'])}) | "
            f"{s['at']}/{len(s['seeds'])} | {_pct(sh['value'])} [{_pct(sh['low'])}, "
            f"{_pct(sh['high'])}] | {med['value']:.0f} {mci} | {_by_seed(s['stalled'])} | "
            f"{_by_seed(s['short'])} | {'yes' if s['holds'] else 'no'} |")
    lines.append("")
    for name, s in summ.items():
        sh, n = s["share"], len(s["seeds"])
        head = (f"- **{name}** reaches {_pct(AT)} of the optimum on {s['at']} of its {n} "
                f"held-out seeds ({_pct(sh['value'])}, 95% interval {_pct(sh['low'])} to "
                f"{_pct(sh['high'])}): ")
        if s["holds"]:
            verdict = f"it holds the bar of {_pct(BAR)} of seeds on these seeds"
        elif sh["high"] < BAR:
            verdict = (f"it does not hold the bar of {_pct(BAR)}, and even the interval's "
                       "upper end is below it")
        else:
            verdict = f"it does not hold the bar of {_pct(BAR)} of seeds"
        stalled = "; ".join(f"seed {seed} stalled (return {g:.0f})" for seed, g in s["stalled"])
        near = [seed for seed, g in s["short"] if g >= AT * best - 1]
        close = (f" Of its seeds short of {AT * best:g}, {len(near)} ended within one point "
                 f"of it (seed{'s' if len(near) > 1 else ''} "
                 f"{', '.join(map(str, near))}).") if near else ""
        lines.append(head + verdict + "; " + (stalled or "no seed stalled") + "." + close)
    for name, got in data.get("held_out", {}).get("pending", {}).items():
        runs = {r["seed"]: r["greedy_return"] for r in data["runs"] if r["algo"] == name}
        so_far = f"seeds run so far: {_by_seed(list(runs.items()))}" if got else "no seed run yet"
        lines.append(f"- **{name}**: not judged, the record was cut while the run was still "
                     f"going ({len(got)} of {len(data['held_out']['seeds'])} seeds; "
                     f"{so_far}).")
    lows = sorted({_pct(s["share"]["low"]) for s in summ.values()}, key=lambda t: int(t[:-1]))
    if summ and all(s["share"]["low"] < BAR for s in summ.values()):
        span = (f"lower end {lows[0]}" if len(lows) == 1
                else f"lower ends {lows[0]} to {lows[-1]}")
        lines.append("")
        lines.append(f"No recipe's interval lies wholly at or above {_pct(BAR)} ({span}): "
                     "so few seeds cannot show that a recipe meets the bar on new seeds, "
                     "only whether it met it on these.")
    return "\n".join(lines)


def held_out_line(data: dict) -> str:
    """One sentence: which recipes hold the bar on the held-out seeds, with their counts."""
    summ = held_out_summary(data)
    seeds = data.get("held_out", {}).get("seeds") or sorted({r["seed"] for r in data["runs"]})
    hold = [n for n, s in summ.items() if s["holds"]]
    miss = [n for n in summ if n not in hold]
    pending = list(data.get("held_out", {}).get("pending", {}))

    def counts(names: list[str]) -> str:
        return " and ".join(f"{summ[n]['at']} of {len(summ[n]['seeds'])}" for n in names)

    def who(names: list[str], one: str, many: str) -> str:
        return f"{' and '.join(names)} {one if len(names) == 1 else many}"

    said = ([f"{who(hold, 'reaches', 'reach')} {_pct(AT)} of the optimum on at least "
             f"{_pct(BAR)} of them ({counts(hold)})"] if hold else [])
    if miss:
        said.append(f"{who(miss, 'does', 'do')} not" + (
            "" if hold else f" reach {_pct(AT)} of the optimum on at least {_pct(BAR)} of them") +
            f" ({counts(miss)})")
    if pending:
        said.append(f"{' and '.join(pending)}: not yet judged (the run was still going when "
                    "its record was cut)")
    return (f"On the held-out seeds {_seed_span(seeds).replace('-', ' to ')} (fixed before the "
            f"run; no committed run used them), {'; '.join(said)}.")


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
    if HELDOUT.exists():
        held = json.loads(HELDOUT.read_text(encoding="utf-8"))
        blocks["heldout"] = held_out_table(held)
        blocks["heldout-machine"] = machine_line(held)
        blocks["heldout-line"] = held_out_line(held)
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
        raise ParameterError("cannot merge results of different tasks or machines")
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
                        help="rebuild this page's generated blocks from --out (and the "
                             "probes and held-out files)")
    parser.add_argument("--held-out", action="store_true",
                        help="--seeds were fixed before this run as held-out seeds: refused "
                             "if the committed benchmark or probes ran any of them; recorded "
                             "in --out (with --merge: the merged runs must be exactly --seeds)")
    parser.add_argument("--note", default="",
                        help="with --held-out: how the seeds were chosen (recorded)")
    parser.add_argument("--from-log", type=Path, nargs="+", default=None, metavar="FILE",
                        help="with --held-out: record a held-out run still going, from the "
                             "results files of its finished parts and the printed lines of "
                             "the parts still running (the run's --algos and --seeds); the "
                             "algorithms not done are marked pending")
    args = parser.parse_args(argv)
    try:
        return _main(args)
    except CartposError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _seed_range(text: str) -> list[int]:
    """``A:B`` as the seeds ``A .. B-1``; refused unless ``0 <= A < B``."""
    lo, sep, hi = text.partition(":")
    try:
        seeds = list(range(int(lo), int(hi)))
    except ValueError:
        seeds = []
    if not sep or not seeds or seeds[0] < 0:
        raise ParameterError(f"--seeds must be A:B with 0 <= A < B, got {text!r}")
    return seeds


def _main(args: argparse.Namespace) -> int:
    import cartpos  # noqa: F401  (registers the environments)
    from cartpos.infra.io import write_json

    seeds = _seed_range(args.seeds)
    if args.held_out:
        if args.out is None or args.into:
            raise ParameterError("--held-out records its runs alone: give --out, not --into")
        check_held_out(seeds, earlier_seeds())
    if args.from_log is not None:
        if not args.held_out or args.merge:
            raise ParameterError("--from-log records a held-out run: give --held-out, "
                                 "not --merge")
        names = args.algos.split(",")
        parts = [json.loads(f.read_text(encoding="utf-8")) if f.suffix == ".json"
                 else record_from_log(f, names, args.parallel) for f in args.from_log]
        for f, part in zip(args.from_log, parts, strict=True):
            for name, recipe in part["recipes"].items():
                if name not in names or not _same(recipe, RECIPES.get(name)):
                    raise ParameterError(f"{f}: {name} did not run with this file's recipe "
                                         f"of {', '.join(names)}")
        record = {**merge(parts), "source": f"{len(args.from_log)} files of a run still going "
                  f"({sum(len(p['runs']) for p in parts)} runs so far)"}
        data = mark_held_out(record, seeds, earlier_seeds(), args.note, in_progress=True)
        write_json(args.out, data)
        print(held_out_table(data))
        return 0
    if args.merge:
        data = merge([json.loads(p.read_text(encoding="utf-8")) for p in args.merge])
        if args.held_out:
            data = mark_held_out(data, seeds, earlier_seeds(), args.note)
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
    names = args.algos.split(",")
    print(f"cores {os.cpu_count()}, load average {os.getloadavg()}", flush=True)
    best = optimum()
    rows = []
    for name in names:
        for seed in seeds:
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
        if args.into and args.out.exists():
            data = merge([json.loads(args.out.read_text(encoding="utf-8")), data])
            print(table(data["summary"], data["optimum"]))
        if args.held_out:
            data = mark_held_out(data, seeds, earlier_seeds(), args.note)
        write_json(args.out, data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

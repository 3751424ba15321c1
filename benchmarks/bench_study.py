"""Throughput, memory and the cost of a kill of ``cartpos study run`` on the paper's study.

Run ``python benchmarks/bench_study.py [--runs 100000] [--small 10000] [--kills 3]
[--reproduce]``. Everything runs in fresh ``cartpos`` processes on this machine, and the
machine's cores and load average are printed beside the numbers:

* **throughput**: ``cartpos study run paper --seeds 0:N`` (the paper's study,
  ``studies/paper.toml``: R1-R3 x three integrators, the paper's protocol) for ``--runs``
  runs into a fresh store: wall time, runs/s, agent steps/s (goal: 100,000 runs in at most
  5 minutes on 2 cores);
* **peak memory** (``ru_maxrss`` of the child) for ``--small`` and ``--runs`` runs: it must
  not grow with the number of runs (goal: at most 1 GiB);
* **the cost of a kill**: a study run is killed with SIGKILL at ``--kills`` moments; each
  time the store is checked (``PRAGMA integrity_check``), and the work lost is measured as the
  time from the last committed chunk to the kill, against the time one chunk takes (goal: at
  most one chunk); a final rerun completes the store;
* **expression rewards** (when the build has them): runs/s of R1 written as
  ``reward_expr = "-(x_next - r)**2"`` against the built-in R1 (goal: at least half);
* ``--reproduce``: wall time and peak memory of ``cartpos reproduce --seeds 1000``.
"""

from __future__ import annotations

import argparse
import itertools
import os
import resource
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"),
                                                    os.environ.get("PYTHONPATH", "")]),
       "MPLBACKEND": "Agg"}
CMD = [sys.executable, "-m", "cartpos.cli.main"]
sys.path.insert(0, str(ROOT / "src"))
from cartpos.study.store import count_runs  # noqa: E402
from records import Record, add_json_option  # noqa: E402

PAPER_RUNS_PER_SEED = 9

MEASURES = ("src/cartpos/study", "src/cartpos/learn", "src/cartpos/analysis",
            "src/cartpos/cli", "studies/paper.toml", "src/cartpos/infra/pages.py",
            "src/cartpos/core/pcg64.py")
"""The code the figures depend on (a change to it makes the record stale)."""


def load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f}"


def child(args: list[str]) -> dict:
    """Run ``cartpos ARGS`` in a fresh process: wall time, its peak RSS, its output."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    proc = subprocess.run([*CMD, *args], env=ENV, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if proc.returncode:
        raise SystemExit(f"cartpos {' '.join(args)} failed:\n{proc.stderr}")
    # ru_maxrss of RUSAGE_CHILDREN is the largest child so far: run the small case first
    return {"wall_s": wall, "peak_rss_mib": max(peak, before) / 1024, "stdout": proc.stdout,
            "grew": peak > before}


def steps_of(store: Path) -> int:
    """Agent steps of every run in ``store`` (its metrics' ``total_steps``), read by cartpos."""
    sys.path.insert(0, str(ROOT / "src"))
    from cartpos.study.store import open_reader

    reader = open_reader(store)
    try:
        return sum(int(m["total_steps"]) for cid in reader.counts()
                   for _, m in reader.read(cid, ("metrics",)))
    finally:
        reader.close()


def throughput(tmp: Path, runs: int, small: int) -> dict:
    out = {}
    for n in sorted({small, runs}):
        seeds = -(-n // PAPER_RUNS_PER_SEED)
        store = tmp / f"paper-{n}.sqlite"
        print(f"  {seeds * PAPER_RUNS_PER_SEED} runs (load {load()}) ...", flush=True)
        r = child(["study", "run", "paper", "--seeds", f"0:{seeds}", "--store", str(store),
                   "--no-progress"])
        total = count_runs(store)
        steps = steps_of(store)
        out[n] = {"runs": total, "wall_s": r["wall_s"], "runs_per_s": total / r["wall_s"],
                  "agent_steps_per_s": steps / r["wall_s"], "peak_rss_mib": r["peak_rss_mib"],
                  "store_mib": store.stat().st_size / 2**20, "load_after": load()}
        print(f"    {total} runs in {r['wall_s']:.1f} s wall ({total / r['wall_s']:.0f} runs/s, "
              f"{steps / r['wall_s'] / 1e6:.1f} M agent-steps/s), peak RSS "
              f"{r['peak_rss_mib']:.0f} MiB, store {out[n]['store_mib']:.0f} MiB", flush=True)
    return out


def kill_cost(tmp: Path, kills: int, seeds: int = 400) -> dict:
    store = tmp / "killed.sqlite"
    args = [*CMD, "study", "run", "paper", "--seeds", f"0:{seeds}", "--store", str(store),
            "--no-progress"]
    total = seeds * PAPER_RUNS_PER_SEED
    records = []
    for k in range(kills):
        proc = subprocess.Popen(args, env=ENV, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        start = count_runs(store)
        target = start + (total - start) * (k + 1) // (kills + 2)
        commits: list[tuple[float, int]] = []
        last = start
        while proc.poll() is None:
            n = count_runs(store)
            if n != last:
                commits.append((time.perf_counter(), n))
                last = n
            if n >= target:
                time.sleep(0.05 + 0.1 * k)  # land between two commits
                break
            time.sleep(0.002)
        t_kill = time.perf_counter()
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        n = count_runs(store)
        if n != last:
            commits.append((t_kill, n))
        conn = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
        ok = conn.execute("PRAGMA integrity_check").fetchone()[0]
        dup = conn.execute("SELECT COUNT(*) - COUNT(DISTINCT cell || ':' || seed) "
                           "FROM runs").fetchone()[0]
        conn.close()
        gaps = [b[0] - a[0] for a, b in itertools.pairwise(commits)]
        chunk_s = max(gaps) if gaps else float("nan")
        lost_s = t_kill - commits[-1][0] if commits else float("nan")
        records.append({"stored": n, "integrity": ok, "duplicates": dup,
                        "lost_s": lost_s, "chunk_s": chunk_s,
                        "lost_chunks": lost_s / chunk_s if gaps else None})
        print(f"  kill {k + 1}: {n} of {total} runs stored, integrity {ok}, duplicates {dup}; "
              f"work lost {lost_s:.2f} s, one chunk takes up to {chunk_s:.2f} s", flush=True)
    r = child(["study", "run", "paper", "--seeds", f"0:{seeds}", "--store", str(store),
               "--no-progress"])
    print(f"  rerun: {r['stdout'].strip()}; store now {count_runs(store)} runs", flush=True)
    return {"kills": records, "final": count_runs(store)}


def expr_speed(tmp: Path, seeds: int) -> dict | None:
    from cartpos.rewards import get_reward

    try:
        get_reward("expr:x")
    except ValueError:
        print("  skipped: expression rewards are not in this build", flush=True)
        return None
    out = {}
    for name, key in (("builtin", 'reward = "quadratic"'),
                      ("expression", 'reward_expr = "-(x_next - r)**2"')):
        f = tmp / f"{name}.toml"
        f.write_text(f'name = "{name}"\nseeds = "0:{seeds}"\n[base]\n{key}\ndt = 0.2\n'
                     'integrator = "paper-code"\n')
        r = child(["study", "run", str(f), "--store", str(tmp / f"{name}.sqlite"),
                   "--no-progress"])
        out[name] = seeds / r["wall_s"]
        print(f"  {name}: {seeds} runs in {r['wall_s']:.1f} s ({out[name]:.0f} runs/s)",
              flush=True)
    out["ratio"] = out["expression"] / out["builtin"]
    print(f"  expression / builtin throughput: {out['ratio']:.2f}", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100_000)
    ap.add_argument("--small", type=int, default=10_000)
    ap.add_argument("--kills", type=int, default=3)
    ap.add_argument("--expr-runs", type=int, default=5000)
    ap.add_argument("--reproduce", action="store_true")
    add_json_option(ap, "study")
    args = ap.parse_args()
    rec = Record("study", measures=MEASURES, note=args.note)
    cores = len(os.sched_getaffinity(0))
    print(f"machine: {cores} cores, {os.cpu_count()} CPUs; load average {load()}", flush=True)
    res: dict = {"cores": cores, "load_before": load()}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print("warm-up (engine cache) ...", flush=True)
        child(["study", "run", "paper", "--seeds", "0:1", "--store", str(tmp / "w.sqlite"),
               "--no-progress"])
        print("throughput and peak memory:", flush=True)
        res["throughput"] = throughput(tmp, args.runs, args.small)
        if args.kills > 0:
            print("cost of a kill:", flush=True)
            res["kill"] = kill_cost(tmp, args.kills)
        if args.expr_runs > 0:
            print("expression rewards:", flush=True)
            res["expr"] = expr_speed(tmp, args.expr_runs)
        if args.reproduce:
            print("cartpos reproduce --seeds 1000:", flush=True)
            r = child(["reproduce", "--seeds", "1000", "--out", str(tmp / "rep"),
                       "--no-progress"])
            res["reproduce"] = {"wall_s": r["wall_s"], "peak_rss_mib": r["peak_rss_mib"]}
            print(f"  {r['wall_s']:.1f} s wall, peak RSS {r['peak_rss_mib']:.0f} MiB",
                  flush=True)
    res["load_after"] = load()
    print(f"load average after: {res['load_after']}", flush=True)
    if args.json:
        add_figures(rec, res)
        print(f"wrote {rec.write(args.json, res)}")


def add_figures(rec: Record, res: dict) -> None:
    """The record's figures: the big and small studies, a kill's cost, expressions, reproduce."""
    th = res["throughput"]
    for tag, n in (("big", max(th)), ("small", min(th))):
        r = th[n]
        rec.figure(f"{tag}_runs", r["runs"], "count", f"runs of the paper's study ({tag})")
        rec.figure(f"{tag}_wall_s", r["wall_s"], "s", f"wall s of those {r['runs']} runs")
        rec.figure(f"{tag}_runs_per_s", r["runs_per_s"], "runs/s",
                   f"runs/s of those {r['runs']} runs")
        rec.figure(f"{tag}_peak_mib", r["peak_rss_mib"], "MiB",
                   f"peak memory of the {r['runs']}-run study")
    big = th[max(th)]
    rec.figure("big_agent_steps_per_s", big["agent_steps_per_s"] / 1e6, "M agent-steps/s",
               f"agent-steps per wall second of the {big['runs']}-run study")
    rec.figure("big_store_mib", big["store_mib"], "MiB", f"store of {big['runs']} runs")
    kills = [k for k in res.get("kill", {}).get("kills", []) if k.get("lost_chunks") is not None]
    if kills:
        rec.figure("kill_lost_chunks", max(k["lost_chunks"] for k in kills), "x",
                   f"most work a SIGKILL lost, in chunks ({len(kills)} kills)")
    if res.get("expr"):
        rec.figure("expr_ratio", res["expr"]["ratio"], "x",
                   "runs/s of R1 as an expression over the built-in R1")
    if res.get("reproduce"):
        rec.figure("reproduce_wall_s", res["reproduce"]["wall_s"], "s",
                   "wall s of cartpos reproduce --seeds 1000")
        rec.figure("reproduce_peak_mib", res["reproduce"]["peak_rss_mib"], "MiB",
                   "peak memory of cartpos reproduce --seeds 1000")


if __name__ == "__main__":
    main()

"""The Ray backend on a two-node cluster on this machine against the local backend.

Run ``python benchmarks/bench_ray.py [--seeds 300] [--repeats 2] [--sweep-seeds 150]
[--chunks 4,16,64,256,1024]`` (needs ``pip install -e '.[test]'``, which brings Ray). It starts a
two-node Ray cluster with ``ray.cluster_utils.Cluster`` (one CPU per node, both on 127.0.0.1,
so the two nodes together have the two cores the local backend uses) and prints the machine's
cores and load average beside every number:

* **throughput**: the paper's study (``studies/paper.toml``: R1-R3 x three integrators, the
  paper's protocol) for ``--seeds`` seeds, run by the local backend and by the Ray backend in
  turn, ``--repeats`` times each, into fresh stores; runs/s of the training phase (after the
  engine is loaded) and of the whole call, and the Ray / local ratio of the medians (goal:
  at least 0.7). The Ray stores are checked to equal the local one, row for row.
* **chunk size**: for each of ``--chunks``, the Ray backend on ``--sweep-seeds`` seeds once
  as it is and once with one worker process killed (SIGKILL) half-way through the time the
  first took: runs/s (the cost of scheduling small chunks), the seconds one chunk takes on one
  CPU (the most a failure can cost each task that dies), the runs trained again and the extra
  wall time of the run with the kill.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src"), str(ROOT / "tests")]
os.environ.pop("RAY_ADDRESS", None)

from cartpos.study import ray_backend  # noqa: E402
from cartpos.study.ray_backend import RayBackend  # noqa: E402
from cartpos.study.runner import plan_chunks, run_study  # noqa: E402
from cartpos.study.spec import load_study  # noqa: E402
from cartpos.study.store import open_reader  # noqa: E402
from records import Record, add_json_option  # noqa: E402

MEASURES = ("src/cartpos/study", "src/cartpos/learn", "src/cartpos/infra/pages.py",
            "src/cartpos/core/pcg64.py")
"""The code the figures depend on (a change to it makes the record stale)."""

NODE = {"num_cpus": 1, "node_ip_address": "127.0.0.1"}
CPUS = 2
"""CPUs of the benchmark's cluster (two nodes of one)."""


def load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f}"


def dump(path: Path) -> list:
    store = open_reader(path)
    try:
        return store.dump()
    finally:
        store.close()


def start_cluster():
    """Head and one worker node, one CPU each, on 127.0.0.1; this process is the driver."""
    ray = ray_backend.import_ray(local=True)
    from ray.cluster_utils import Cluster

    t0 = time.perf_counter()
    cluster = Cluster(initialize_head=True, head_node_args={**NODE, "include_dashboard": False})
    cluster.add_node(**NODE)
    ray.init(address=cluster.address, logging_level="WARNING", log_to_driver=False)
    print(f"  two-node cluster up in {time.perf_counter() - t0:.1f} s", flush=True)
    return ray, cluster


def timed(study, store: Path, backend=None, chunk_size=None) -> dict:
    la = load()
    res = run_study(study, store, backend=backend, chunk_size=chunk_size, progress=False)
    train_s = res.seconds - res.warm_up_s
    return {"runs": res.new, "chunks": res.chunks, "wall_s": res.seconds,
            "warm_up_s": res.warm_up_s, "train_s": train_s, "runs_per_s": res.new / train_s,
            "wall_runs_per_s": res.new / res.seconds, "load_before": la, "load_after": load()}


def say(tag: str, r: dict) -> None:
    print(f"  {tag}: {r['runs']} runs in {r['chunks']} chunks, {r['train_s']:.2f} s training "
          f"({r['runs_per_s']:.0f} runs/s), {r['wall_s']:.2f} s with the engine warm-up "
          f"({r['warm_up_s']:.2f} s); load {r['load_before']} -> {r['load_after']}", flush=True)


def throughput(tmp: Path, seeds: int, repeats: int) -> dict:
    study = load_study("paper", seeds=range(seeds))
    out: dict = {"local": [], "ray": [], "identical": True}
    reference = None
    for k in range(repeats):
        r = timed(study, tmp / f"local-{k}.sqlite")
        say(f"local backend, repeat {k + 1}", r)
        out["local"].append(r)
        reference = reference or dump(tmp / f"local-{k}.sqlite")
        backend = RayBackend(log_to_driver=False)
        r = timed(study, tmp / f"ray-{k}.sqlite", backend=backend)
        r["nodes_used"] = backend.nodes_used()
        say(f"ray backend ({r['nodes_used']} nodes), repeat {k + 1}", r)
        out["ray"].append(r)
        out["identical"] &= dump(tmp / f"ray-{k}.sqlite") == reference
    med = {b: statistics.median(r["runs_per_s"] for r in out[b]) for b in ("local", "ray")}
    out["ratio"] = med["ray"] / med["local"]
    print(f"  median training throughput: local {med['local']:.0f} runs/s, ray "
          f"{med['ray']:.0f} runs/s; ray / local = {out['ratio']:.2f} (goal >= 0.7); stores "
          f"identical: {out['identical']}", flush=True)
    return out


def chunk_sweep(tmp: Path, seeds: int, sizes: list[int]) -> list[dict]:
    from test_study_ray import kill_a_worker_mid_chunk

    study = load_study("paper", seeds=range(seeds))
    out = []
    for size in sizes:
        lengths = [len(c) for c in plan_chunks(study, None, size)]
        clean = timed(study, tmp / f"sweep-{size}.sqlite", RayBackend(log_to_driver=False), size)
        per_chunk = size * CPUS / clean["runs_per_s"]  # a chunk of `size` runs on one CPU
        store = tmp / f"sweep-kill-{size}.sqlite"
        killed: list[int] = []
        backend = RayBackend(log_to_driver=False)
        stop = threading.Event()
        at = time.monotonic() + clean["warm_up_s"] + clean["train_s"] / 2
        thread = kill_a_worker_mid_chunk(killed, lambda at=at: time.monotonic() >= at, stop)
        hit = timed(study, store, backend, size)
        stop.set()
        thread.join()
        redone = sum(lengths[i] for i in backend.resubmitted)
        row = {"chunk_size": size, "chunks": len(lengths), "runs_per_s": clean["runs_per_s"],
               "chunk_s": per_chunk, "killed": len(killed), "resubmitted": len(backend.resubmitted),
               "runs_redone": redone, "extra_wall_s": hit["wall_s"] - clean["wall_s"],
               "load": clean["load_before"]}
        out.append(row)
        print(f"  chunk {size:>5}: {len(lengths):>4} chunks, {row['runs_per_s']:.0f} runs/s, one "
              f"chunk {per_chunk:.2f} s on one CPU; one worker killed: {redone} runs trained "
              f"again, {row['extra_wall_s']:+.2f} s wall (load {row['load']})", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=300, help="seeds of the throughput study")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--sweep-seeds", type=int, default=150, help="seeds of the chunk sweep")
    ap.add_argument("--chunks", default="4,16,64,256,1024", help="chunk sizes of the sweep")
    add_json_option(ap, "ray")
    args = ap.parse_args()
    rec = Record("ray", measures=MEASURES, note=args.note)
    cores = len(os.sched_getaffinity(0))
    print(f"machine: {cores} cores, {os.cpu_count()} CPUs; load average {load()}", flush=True)
    res: dict = {"cores": cores, "load_before": load()}
    ray, cluster = start_cluster()
    res["ray"] = ray.__version__
    try:
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            print("warm-up (engine cache) ...", flush=True)
            run_study(load_study("paper", seeds=range(1)), tmp / "w.sqlite", progress=False)
            print("throughput, paper's study:", flush=True)
            res["throughput"] = throughput(tmp, args.seeds, args.repeats)
            print("chunk size (two-node cluster):", flush=True)
            res["sweep"] = chunk_sweep(tmp, args.sweep_seeds,
                                       [int(s) for s in args.chunks.split(",")])
    finally:
        ray.shutdown()
        cluster.shutdown()
    res["load_after"] = load()
    print(f"load average after: {res['load_after']}", flush=True)
    if args.json:
        add_figures(rec, res)
        print(f"wrote {rec.write(args.json, res)}")


def add_figures(rec: Record, res: dict) -> None:
    """The record's figures: the two backends' median runs/s, their ratio, the sweep's rows."""
    th = res["throughput"]
    runs = th["local"][0]["runs"]
    for backend in ("local", "ray"):
        rec.figure(f"{backend}_runs_per_s", statistics.median(r["runs_per_s"] for r in th[backend]),
                   "runs/s", f"{backend} backend: median training runs/s over {len(th[backend])} "
                   f"repeats of {runs} runs")
    rec.figure("ray_over_local", th["ratio"], "x", "Ray's median runs/s over the local backend's")
    rec.figure("identical_stores", float(th["identical"]), "count",
               "1 if every Ray store equals the local one row for row")
    for row in res.get("sweep", []):
        size = row["chunk_size"]
        rec.figure(f"chunk_{size}_runs_per_s", row["runs_per_s"], "runs/s",
                   f"Ray, chunks of {size} runs: runs/s")
        rec.figure(f"chunk_{size}_redone", row["runs_redone"], "count",
                   f"Ray, chunks of {size} runs: runs trained again after a worker's SIGKILL")


if __name__ == "__main__":
    main()

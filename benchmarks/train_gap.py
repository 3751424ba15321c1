"""The gap between the bare protocol and the commands a user types (``bench_train.py``'s default).

Four paths train the same runs (seeds ``0 .. N-1``: euler, 0.1 m bins, R3 sparse, the paper's
protocol of 100 samples x 30 rounds x 50 steps with Lin's schedule), in interleaved rounds so
the machine's load falls alike on each:

* **sketch**: a throwaway numba sketch of the bare protocol written for this benchmark (a dense
  binned table, one run per seed, nothing kept but the step count), on every core;
* **train_batch**: :func:`cartpos.learn.engine.train_batch` on the same configs, in process
  (the configs made in the timed call, each with
  :meth:`~cartpos.learn.train_config.TrainConfig.with_seed`, as the study runner makes a
  cell's runs);
* **train --seeds**: ``cartpos train --seeds 0:N`` in a fresh process, by its wall time
  (imports, cache load, the study runner, the store and the outputs included);
* **study run**: ``cartpos study run FILE`` of a one-cell study of the same runs, likewise.

Each round also times **start-up**: ``cartpos train --seeds 0:1`` with the same fields in a
fresh process (imports, numba's cache load, the store, one run, its files). The record's
``ceiling`` is, per round, what ``train --seeds 0:N`` would reach against the sketch if its
training took ``train_batch``'s time in process and nothing but that start-up came on top:
``sketch_s / (train_batch_s + startup_s)``.

With ``--before SRC`` a fifth path, **train_batch (before)**, is ``train_batch`` of another
checkout's ``src/`` (the code before a change) in a process of its own, started once and
timed in the same rounds, so a change to the engine is measured side by side.

Figures are agent-steps per second (steps actually taken) and each path's ratio to the sketch
in the same round. The record (JSON) carries the command, the commit, the date, the cores and
the load average at start and end.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"),
                                                    os.environ.get("PYTHONPATH", "")]),
       "MPLBACKEND": "Agg"}
CMD = [sys.executable, "-m", "cartpos.cli.main"]

FIELDS = {"reward": "sparse", "integrator": "euler", "state": "bins:0.1"}
"""The runs' fields (everything else is the paper's protocol, TrainConfig's defaults)."""

PATHS = ("sketch", "train_batch", "train --seeds", "study run")


# ---------------------------------------------------------------- the sketch
@njit(cache=True, nogil=True)
def _sketch_run(u, a, eps, volts, x_min, x_max, target, dt, alpha, beta, width, n_rounds,
                steps, lr, gamma):  # pragma: no cover - compiled
    n_a = volts.size
    n_bins = int((x_max - x_min) / width) + 2
    q = np.zeros((n_bins, n_a))
    n_eps = eps.size
    t = 0
    for _rnd in range(n_rounds):
        x = 0.0
        v = 0.0
        s = int(np.floor((x - x_min) / width))
        for _k in range(steps):
            if t < n_eps and u[t] <= eps[t]:
                act = a[t]
            else:
                act = 0
                best = q[s, 0]
                for j in range(1, n_a):
                    if q[s, j] > best:
                        best = q[s, j]
                        act = j
            x, v = x + dt * v, v + dt * (alpha * v + beta * volts[act])
            d = abs(x - target)
            r = 5.0 if d < 0.1 else (1.0 if d <= 1.0 else 0.0)
            t += 1
            if x < x_min or x > x_max:
                q[s, act] += lr * (r - q[s, act])
                break
            s2 = int(np.floor((x - x_min) / width))
            best = q[s2, 0]
            for j in range(1, n_a):
                best = max(best, q[s2, j])
            q[s, act] += lr * (r + gamma * best - q[s, act])
            s = s2
    return t


def lin_schedule(n_train: int = 30000) -> np.ndarray:
    """Lin's epsilon (the paper's equation 5) at every step while it is positive."""
    eps, out = 1.0, []
    for t in range(1, 10 * n_train):
        if t < 0.3 * n_train or 0.7 * n_train <= t < n_train:
            eps -= 1.0 / (3 * n_train)
        elif t < 0.7 * n_train:
            eps -= 2.0 / n_train
        else:
            break
        out.append(max(eps, 0.0))
        if eps <= 0.0:
            break
    return np.array([1.0, *out])


def sketch(seeds: range, threads: int) -> int:
    """Train ``seeds`` with the sketch on ``threads`` threads; returns the steps taken."""
    eps = lin_schedule()
    volts = np.linspace(-5.0, 5.0, 11)

    def one(seed: int) -> int:
        ss_u, ss_a = np.random.SeedSequence(seed).spawn(2)
        u = np.random.Generator(np.random.PCG64(ss_u)).random(eps.size)
        a = np.random.Generator(np.random.PCG64(ss_a)).integers(0, 11, eps.size, np.int32)
        return int(_sketch_run(u, a, eps, volts, -10.0, 20.0, 10.0, 0.2, -1.0, 10.0, 0.1,
                               3000, 50, 0.05, 0.9))

    with ThreadPoolExecutor(threads) as pool:
        return sum(pool.map(one, seeds))


# ---------------------------------------------------------------- the package's paths
def configs(seeds: range):
    from cartpos.learn.train_config import TrainConfig

    base = TrainConfig(**FIELDS)
    return [base.with_seed(s) for s in seeds]


def engine(seeds: range) -> int:
    from cartpos.learn.engine import train_batch

    return int(train_batch(configs(seeds)).total_steps.sum())


def study_file(folder: Path, seeds: range) -> Path:
    path = folder / "gap.toml"
    base = "\n".join(f'{k} = "{v}"' for k, v in FIELDS.items())
    path.write_text(f'name = "gap"\nseeds = "{seeds.start}:{seeds.stop}"\n\n[base]\n{base}\n',
                    encoding="utf-8")
    return path


def cli(args: list[str]) -> float:
    """Wall time of ``cartpos ARGS`` in a fresh process (s)."""
    t0 = time.perf_counter()
    proc = subprocess.run([*CMD, *args], env=ENV, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"cartpos {' '.join(args)} failed:\n{proc.stderr}")
    return wall


def train_cli(seeds: range, folder: Path) -> float:
    out = folder / f"train-{time.monotonic_ns()}"
    flags = [x for k, v in FIELDS.items() for x in (f"--{k}", v)]
    return cli(["train", "--seeds", f"{seeds.start}:{seeds.stop}", *flags, "--out", str(out),
                "--no-progress"])


def study_cli(seeds: range, folder: Path) -> float:
    store = folder / f"gap-{time.monotonic_ns()}.sqlite"
    return cli(["study", "run", str(study_file(folder, seeds)), "--store", str(store),
                "--no-progress"])


_BEFORE_WORKER = """
import sys, time
sys.path.insert(0, sys.argv[1])
import train_gap
seeds = range(int(sys.argv[2]))
steps = train_gap.engine(seeds)  # loads the engine, and the steps to compare
print(steps, flush=True)
for _ in sys.stdin:
    t0 = time.perf_counter()
    train_gap.engine(seeds)
    print(time.perf_counter() - t0, flush=True)
"""


class Before:
    """``train_batch`` of the checkout ``src`` in a process of its own, timed on request."""

    def __init__(self, src: str, runs: int) -> None:
        env = {**os.environ, "PYTHONPATH": str(Path(src).resolve()), "MPLBACKEND": "Agg"}
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _BEFORE_WORKER, str(Path(__file__).resolve().parent),
             str(runs)], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.steps = int(self._line())

    def _line(self) -> str:
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"train_batch of the checkout before failed (exit "
                             f"{self.proc.wait()})")
        return line

    def seconds(self) -> float:
        """Wall seconds of one ``train_batch`` of the runs, in that process."""
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()
        return float(self._line())

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def commit(checkout: Path = ROOT) -> str:
    """The short commit of ``checkout`` (this one by default), or ``"unknown"``."""
    proc = subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True)
    return proc.stdout.strip() or "unknown"


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def run(runs: int, rounds: int, argv: list[str], before: str | None = None) -> dict:
    """Measure the paths on seeds ``0 .. runs-1``, ``rounds`` interleaved rounds.

    ``before``: also ``train_batch`` of that checkout's ``src/`` (:class:`Before`).
    """
    import numba

    seeds = range(runs)
    paths = PATHS + (("train_batch (before)",) if before else ())
    threads = numba.config.NUMBA_NUM_THREADS
    start = load()
    sketch(range(2), threads)  # compile or load the sketch
    steps = engine(seeds)  # loads the engine; the step count of every package path
    sketch_steps = sketch(seeds, threads)  # its own count (the same protocol, its own code)
    old = Before(before, runs) if before else None
    if old is not None and old.steps != steps:
        raise SystemExit(f"the checkout before took {old.steps} steps, this one {steps}")
    rates: dict[str, list[float]] = {p: [] for p in paths}
    ratio: dict[str, list[float]] = {p: [] for p in paths}
    seconds: dict[str, list[float]] = {p: [] for p in (*paths, "start-up")}
    ceiling: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for rnd in range(rounds):
            at = rnd % len(paths)
            order = paths[at:] + paths[:at]  # each path in each place in turn
            secs: dict[str, float] = {}
            for p in order:
                t0 = time.perf_counter()
                if p == "sketch":
                    n = sketch(seeds, threads)
                    secs[p] = time.perf_counter() - t0
                    rates[p].append(n / secs[p])
                    continue
                if p == "train_batch":
                    engine(seeds)
                    secs[p] = time.perf_counter() - t0
                elif p == "train_batch (before)":
                    secs[p] = old.seconds()
                else:
                    secs[p] = (train_cli if p == "train --seeds" else study_cli)(seeds, folder)
                rates[p].append(steps / secs[p])
            secs["start-up"] = train_cli(range(1), folder)
            ceiling.append(secs["sketch"] / (secs["train_batch"] + secs["start-up"]))
            for p in paths:
                ratio[p].append(rates[p][-1] / rates["sketch"][-1])
            for p in seconds:
                seconds[p].append(secs[p])
            print(f"round {rnd + 1}: " + ", ".join(
                f"{p} {rates[p][-1] / 1e6:.1f} M/s ({ratio[p][-1]:.2f})" for p in paths)
                + f"; start-up {secs['start-up']:.2f} s (ceiling {ceiling[-1]:.2f})"
                + f"; load {' '.join(map(str, load()))}", flush=True)
    if old is not None:
        old.close()
    return {
        "benchmark": "train_gap",
        "command": "python benchmarks/bench_train.py " + " ".join(argv),
        "commit": commit(),
        "date": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "cores": os.cpu_count(), "numba_threads": threads,
        "load_start": start, "load_end": load(),
        "runs": runs, "rounds": rounds, "fields": FIELDS,
        "unit": "ratio of agent-steps/s to the sketch's in the same round",
        "value": {p: [round(x, 4) for x in ratio[p]] for p in paths},
        "steps": {"sketch": sketch_steps, "package": steps},
        "steps_per_s": {p: [round(x) for x in rates[p]] for p in paths},
        "seconds": {p: [round(x, 3) for x in seconds[p]] for p in seconds},
        "ceiling": [round(x, 4) for x in ceiling],
    }


def main(runs: int, rounds: int, out: str | None, argv: list[str],
         before: str | None = None) -> int:
    argv = list(argv)
    if "--gap-json" in argv:  # where the record goes is not how it was measured
        at = argv.index("--gap-json")
        del argv[at:at + 2]
    res = run(runs, rounds, argv, before)
    if before:  # the command as a reader reruns it: no path of this machine, the commit named
        res["command"] = res["command"].replace(before, "BEFORE/src")
        res["before_commit"] = commit(Path(before).resolve().parent)
    print(f"runs {runs}, {rounds} rounds, {res['cores']} cores, load {res['load_start']} -> "
          f"{res['load_end']}")
    for p in res["value"]:
        v = res["value"][p]
        print(f"  {p:14s} {min(v):.2f}-{max(v):.2f} of the sketch")
    print(f"  start-up {min(res['seconds']['start-up']):.2f}-"
          f"{max(res['seconds']['start-up']):.2f} s: train --seeds could reach at most "
          f"{min(res['ceiling']):.2f}-{max(res['ceiling']):.2f} of the sketch")
    if out:
        Path(out).write_text(json.dumps(res, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return 0

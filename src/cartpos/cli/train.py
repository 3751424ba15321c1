"""``cartpos train``: train tabular Q-learning with the paper's protocol.

One run (``--seed N``) or many (``--seeds A:B``, the seeds ``A .. B-1``) in one call. The
compiled engine (``--engine compiled``; ``auto``, the default, picks it) gives results
identical to the plain-Python reference (``--engine reference``), to the bit, for built-in
rewards, reward expressions (``--reward-expr``) and ``module:function`` rewards that numba can
compile; one it cannot is trained with the reference engine, and a line on stderr says so.
With ``--seeds`` the runs are a study of one config, trained by the study runner into a store
(``--store``, default ``--out/runs.sqlite``) chunk by chunk, so the number of runs does not
decide the memory and a killed or repeated call trains only the runs the store lacks
(``--backend ray`` trains the chunks as Ray tasks). With no output option the command prints a
summary on stdout: one run's final average reward, greedy rollout (total reward, settling,
steady state) and times; with ``--seeds`` a table of medians with 95% intervals over the runs.
``--out`` also keeps the files, ``--json`` prints the record (with ``--seeds``: the summary)
instead, ``--jsonl`` every run's record. Times are wall times of the process (start-up, the
engine's load or compile and the store included), so a rate per wall second is the command's
pace, not the engine's (that is in docs/benchmarks.md). Results go to stdout; progress bars and
notices to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

from cartpos.analysis import criteria
from cartpos.analysis.metrics import TRAJECTORY_KEYS
from cartpos.analysis.stats import CONFIDENCE, binomial_median
from cartpos.cli.common import (
    add_agent_args,
    add_cart_args,
    add_chunk_args,
    add_engine_arg,
    add_force_arg,
    check_chunk_args,
    config_from_args,
    engine_option,
    grid_size,
    integrator_option,
    out_option,
    positive_int,
    print_json,
    seed_option,
    seeds_option,
)
from cartpos.cli.deep import add_deep_args
from cartpos.cli.human_text import (
    describe_rollout,
    physics_words,
    plural,
    rate,
    summary_lines,
)
from cartpos.errors import CartposError, ConfigError
from cartpos.infra.io import (
    atomic_file,
    claim_output,
    columns_csv_text,
    output_dir,
    write_json,
)
from cartpos.infra.resources import check_disk, check_memory, train_disk, train_memory, usable_cores
from cartpos.infra.wallclock import wall_s as wall_since
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import reward_label, trial_call

SEEDS_CHUNK = 256
"""Runs per chunk the ``--seeds`` study records, and per piece of the files written from it
(the chunks trained are sized from their measured pace unless ``--chunk-size`` is given:
:class:`cartpos.study.runner.ChunkPace`)."""

SEEDS_FILES: tuple[str, ...] = ("runs.json", "runs.csv", "learning_curves.csv", "greedy.csv")
"""What ``--seeds --out`` writes."""

SEEDS_STORE = "runs.sqlite"
"""The store of ``--seeds`` in ``--out`` (beside the output set, not in it: it outlives a kill)."""

SEEDS_STUDY = "train"
"""Name of the one-cell study ``--seeds`` runs (recorded in its store)."""


def add_parser(sub) -> None:
    """Register the ``train`` subcommand."""
    p = sub.add_parser("train", help="train a Q-learning agent (the paper's protocol)",
                       description=__doc__)
    add_cart_args(p)
    add_agent_args(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--seed", type=int, default=None, help="root seed, 0 .. 2**63-1 (0)")
    g.add_argument("--seeds", default=None, metavar="A:B",
                   help="train the seeds A, A+1, ..., B-1 in one call")
    add_engine_arg(p)
    p.add_argument("--out", default=None,
                   help="folder for run.json, qtable.npz, trajectories.csv, rounds.csv (with "
                        "--seeds: runs.json (the summary), runs.csv (one row per run), "
                        "learning_curves.csv, greedy.csv); replaced as one set, other files "
                        "in it are kept")
    add_force_arg(p)
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true",
                     help="print the run record on stdout as JSON instead of the human "
                          "summary (with --seeds: the summary, its times named for what "
                          "they measure: train_s, wall_s, steps_per_wall_s)")
    out.add_argument("--jsonl", action="store_true",
                     help="with --seeds: print every run's full record on stdout, one JSON "
                          "line per run, in seed order (the summary then goes to stderr)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--store", default=None, metavar="PATH",
                   help="with --seeds: the SQLite store the runs are trained into, chunk by "
                        "chunk; a rerun trains only the runs it lacks (default "
                        f"--out/{SEEDS_STORE}; without --out, a temporary store)")
    add_chunk_args(p, "as many as a few seconds train, from the pace measured so far",
                   scope="with --seeds: ")
    add_deep_args(p)  # --agent, --timesteps, --n-envs (cartpos.cli.deep)
    p.add_argument("--potential", default="", metavar="PHI",
                   help="shape the reward with the potential PHI, an expression of x, v and r "
                        "such as '-abs(x - r)': Q-learning learns from reward + gamma "
                        "PHI(x_next, v_next) - PHI(x, v), with PHI = 0 off the track, which "
                        "leaves the optimal policies unchanged (Ng, Harada and Russell 1999); "
                        "the curves and rollouts report the base reward")
    take_expressions(p)
    p.set_defaults(func=run)


EXPRESSION_OPTIONS: tuple[str, ...] = ("--reward-expr", "--potential")
"""Options whose value is an expression, taken as written even when it starts with ``-``."""


def glue_expressions(argv: list[str],
                     options: tuple[str, ...] = EXPRESSION_OPTIONS) -> list[str]:
    """``["--reward-expr", "-x"]`` as ``["--reward-expr=-x"]``, for every option of ``options``.

    argparse takes a value that starts with ``-`` and holds no space for an option of its own
    ("expected one argument"); the ``=`` form is never read so. Nothing after a bare ``--``
    is touched.

    Examples
    --------
    >>> glue_expressions(["--seed", "0", "--reward-expr", "-(x_next-r)**2", "--json"])
    ['--seed', '0', '--reward-expr=-(x_next-r)**2', '--json']
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--":
            out.extend(argv[i:])
            break
        if a in options and i + 1 < len(argv):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def take_expressions(parser: argparse.ArgumentParser) -> None:
    """Make ``parser`` read the value of every :data:`EXPRESSION_OPTIONS` option as written."""
    parse = parser.parse_known_args

    def parse_known_args(args=None, namespace=None):
        return parse(glue_expressions(list(sys.argv[1:] if args is None else args)), namespace)

    parser.parse_known_args = parse_known_args  # the subcommand action calls this


def shaped_config(args: argparse.Namespace, config: TrainConfig) -> TrainConfig:
    """``config`` with ``--potential`` (checked: one line naming it if bad)."""
    return config.replace(potential=args.potential) if args.potential else config


def choose_engine(engine: str | None, config: TrainConfig) -> str:
    """The engine that trains ``config``: ``"compiled"`` or ``"reference"``.

    A user reward is loaded and called once first (:func:`cartpos.rewards.trial_call`), so a
    broken one is refused before any work. Then :func:`cartpos.learn.single_run.resolve_engine`:
    ``auto`` trains a reward numba cannot compile with the reference engine, with one line on
    stderr saying so; ``--engine compiled`` refuses it.
    """
    engine = engine_option("auto" if engine is None else engine)
    trial_call(config.reward, config.cart, config.integrator, config.voltages[0])
    from cartpos.learn.single_run import resolve_engine

    return resolve_engine(engine, config)


def check_sizes(args: argparse.Namespace, config: TrainConfig, engine: str, runs: int,
                voltages: tuple[float, float] | None = None) -> None:
    """Refuse a run whose memory (or ``--out`` disk) cannot fit, with the estimate.

    ``voltages`` gives ``(count, step)`` of a voltage grid not built yet (``config`` then
    holds a stand-in set).
    """
    count = len(config.voltages) if voltages is None else voltages[0]
    what = (f"train --seeds {args.seeds}" if args.seeds is not None else
            f"train with {config.samples} samples x {config.rounds} rounds x {config.steps} "
            f"steps and {count:.6g} voltages")
    hint = "use fewer samples, rounds, steps or voltages" + (
        "" if runs == 1 else " (the number of seeds costs only a little per run)")
    check_memory(train_memory(config, engine, runs=runs, chunk=SEEDS_CHUNK, threads=usable_cores(),
                              out=bool(args.out), voltages=voltages), what, hint)
    if args.out:
        check_disk(args.out, train_disk(config, runs=runs), what,
                   "write elsewhere or train less")


def check_args(args: argparse.Namespace) -> range | None:
    """The checks every agent's ``cartpos train`` shares, before any work; returns ``--seeds``.

    ``--seed``, ``--seeds``, ``--engine``, ``--integrator``, the budgets (``--samples``,
    ``--rounds``, ``--steps``, ``--n-train``, ``--timesteps``, ``--n-envs``), ``--out`` and the
    output options, with the messages every other command gives for the same values.
    """
    if args.seed is not None:
        seed_option("--seed", args.seed)
    seeds = seeds_option(args.seeds) if args.seeds is not None else None
    engine_option(args.engine)
    integrator_option(args.integrator)
    for name in ("samples", "rounds", "steps", "n_train", "timesteps", "n_envs"):
        value = getattr(args, name, None)
        if value is not None:
            positive_int("--" + name.replace("_", "-"), value)
    out_option(args.out)
    if args.jsonl and seeds is None:
        raise ConfigError("--jsonl prints one line per run of --seeds A:B; for one run use "
                          "--json")
    check_chunk_args(args)
    for flag, given in (("--store", args.store is not None),
                        ("--chunk-size", args.chunk_size is not None),
                        ("--backend ray", args.backend != "local")):
        if given and seeds is None:
            raise ConfigError(f"{flag} trains the runs of --seeds A:B; for one run leave it out")
    return seeds


TABULAR_ONLY: tuple[str, ...] = ("lr", "epsilon0", "schedule", "n_train", "state", "samples",
                                  "rounds")
"""Options of tabular Q-learning alone (their defaults are :class:`TrainConfig`'s)."""


def check_tabular_only(args: argparse.Namespace) -> None:
    """Refuse a tabular-only option given to a deep agent (a value other than its default).

    An option at its default cannot be told from one not given; any other value would be
    ignored by the deep agents, so it is refused, naming the option.
    """
    defaults = TrainConfig()
    for name in TABULAR_ONLY:
        value = getattr(args, name, None)
        if value is not None and value != getattr(defaults, name):
            raise ConfigError(f"--{name.replace('_', '-')} {value!r} is a tabular Q-learning "
                              f"option; it does not apply to --agent {args.agent}")


def run(args: argparse.Namespace) -> int:
    """Run ``cartpos train``: check every argument, then train and report or save."""
    args.t_start = time.perf_counter()
    seeds = check_args(args)
    if getattr(args, "agent", "tabular") == "tabular":
        for flag, value in (("--timesteps", args.timesteps), ("--n-envs", args.n_envs)):
            if value is not None:
                raise ConfigError(f"{flag} {value} is for the deep agents (--agent dqn, ppo, "
                                  "sac or td3); the tabular agent's budget is --samples, "
                                  "--rounds and --steps")
    if getattr(args, "agent", "tabular") != "tabular":  # deep agents: cartpos.deep
        from cartpos.cli.deep import run_cli

        check_tabular_only(args)
        if args.potential:
            raise ConfigError("--potential shapes tabular Q-learning; the deep agents take a "
                              "shaped env (cartpos.envs.env: potential=...) instead")

        return run_cli(args)
    out = out_option(args.out)
    first = seeds[0] if seeds is not None else (args.seed or 0)
    runs = 1 if seeds is None else len(seeds)
    grid = grid_size(args.voltages)
    if grid is not None:  # size a voltage grid before building it (10^7 values take long)
        stand_in = shaped_config(args, config_from_args(args, first, voltages=(-1.0, 1.0)))
        sizing_engine = "reference" if engine_option(args.engine) == "reference" else "compiled"
        check_sizes(args, stand_in, sizing_engine, runs, voltages=grid)
    config = shaped_config(args, config_from_args(args, first))
    engine = choose_engine(args.engine, config)
    check_sizes(args, config, engine, runs)
    if seeds is None:  # one run: its files (single_run imports pandas, --seeds needs none)
        from cartpos.learn.single_run import SINGLE_RUN_FILES as names
    else:
        names = SEEDS_FILES
    with claim_output(out, names, force=args.force) if out is not None else \
            contextlib.nullcontext():
        if engine == "compiled" and seeds is None:  # one small run: no first compile
            from cartpos.learn.single_run import skip_cold_compile

            engine = skip_cold_compile(args.engine, engine, config)
        if engine == "compiled":  # load or compile the kernels before any progress bar
            from cartpos.learn.engine import ensure_compiled
            from cartpos.learn.engine.compile import specialisation_of

            ensure_compiled(**specialisation_of(config))
        if seeds is not None:
            return run_seeds(args, config, seeds, engine)
        return run_one(args, config, engine)


def run_one(args: argparse.Namespace, config: TrainConfig, engine: str) -> int:
    """Train one run; save it to ``--out`` and/or print its record."""
    from tqdm import tqdm

    from cartpos.learn.single_run import run_record, save_run, train

    bar = tqdm(total=config.samples, desc="training", unit="sample", file=sys.stderr,
               delay=0.5, disable=args.no_progress)
    t0 = time.perf_counter()
    try:
        result = train(config, engine=engine, progress=lambda k: bar.update(k - bar.n))
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    record = {"integrator": config.integrator, **run_record(result)}
    if args.out:
        save_run(result, args.out, record)
    if args.json:
        print_json(record)
        return 0
    lines = one_run_lines(config, engine, record, elapsed, wall_since(args.t_start), args.out)
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


def one_run_lines(config: TrainConfig, engine: str, record: dict, train_s: float,
                  wall_s: float, out: str | None) -> list[str]:
    """The human summary of one run: what was trained, its final reward, greedy rollout, times.

    Parameters
    ----------
    config, engine, record
        The run, the engine that trained it and its record (:func:`run_record`).
    train_s : float
        Time in the training call, s (the engine's load or compile excluded).
    wall_s : float
        Wall time of the process so far, s (start-up and compile included).
    out : str or None
        The ``--out`` folder written, if any.
    """
    m = record["greedy"]["metrics"]
    lines = [
        f"trained {reward_label(config.reward)}{_shaping_words(config)} "
        f"{physics_words(config.integrator, config.dt)}, "
        f"seed {config.seed}, engine {engine}: {record['total_steps']:,} steps, "
        f"{record['n_states']:,} states",
        f"  final reward (average of sample {config.samples}): "
        f"{record['learning_curve'][-1]:.4g}" + _converged_words(record["converged_after"]),
        "  greedy rollout: " + describe_rollout(m, config.steps, band=1.0),
        f"  time: {train_s:.3g} s training, {wall_s:.3g} s wall (the process: start-up and "
        "the engine's load or compile included)",
    ]
    if out:
        from cartpos.learn.single_run import SINGLE_RUN_FILES

        lines.append(f"  wrote {out}/ ({', '.join(SINGLE_RUN_FILES)})")
    return lines


def _shaping_words(config: TrainConfig) -> str:
    return f" shaped by Phi = {config.potential}" if config.potential else ""


def _converged_words(k: int | None) -> str:
    return ("; the learning curve is still changing" if k is None else
            f"; the learning curve stays at it after {plural(k, 'sample')}")


# ---------------------------------------------------------------------- many seeds
STORE_COLUMNS: tuple[str, ...] = ("metrics", "learning_curve", "greedy_positions",
                                  "greedy_velocities", "greedy_voltages", "greedy_rewards")
"""What ``--seeds`` reads back of each run from its store."""


def stored_runs(results, config: TrainConfig, seeds: range | None = None):
    """The runs of the one-cell study ``results`` holds (of ``config``), in seed order.

    ``results`` is the :class:`cartpos.study.results.StudyResults` handle of the runs; they
    are streamed through it (all the study's seeds, or those of ``seeds``), one dict each,
    holding what :func:`run_summary_row` needs: ``seed``, ``curve`` (the learning curve),
    ``greedy`` (the validation rollout), ``steps``, ``states`` and ``metrics`` (the row's
    stored metrics, :mod:`cartpos.study.measure`).
    """
    from cartpos.learn.trajectory import Rollout

    with contextlib.closing(results.rows(STORE_COLUMNS, seeds=seeds)) as rows:
        for _cell, seed, m, curve, x, v, volts, rew in rows:
            g = Rollout(positions=x, velocities=v, voltages=volts, rewards=rew,
                        terminated=bool(m["terminated"]), dt=config.dt)
            yield {"seed": seed, "curve": curve, "greedy": g,
                   "steps": int(m["total_steps"]), "states": int(m["n_states"]), "metrics": m}


class SeedsWriter:
    """Writes ``--seeds``'s summary table, files and JSONL in seed order as runs are stored.

    :meth:`stored` is the study runner's ``on_stored``: each time a chunk is committed, the
    runs after the last one written are read back through the study's handle, a piece of
    :data:`SEEDS_CHUNK` seeds at a time, and written up to the first seed the store still
    lacks, while the next chunk trains. :meth:`finish` writes the rest.

    Parameters
    ----------
    args : argparse.Namespace
        ``--jsonl`` prints each run's record.
    config : TrainConfig
    config_id : str
        The cell's store key.
    results : cartpos.study.results.StudyResults
        The handle of the one-cell study's store (its seeds are the command's).
    table : dict of str to ndarray
        The summary columns, filled in place (one value a seed).
    files : dict of str to file
        ``runs.csv``, ``learning_curves.csv`` and ``greedy.csv``, open for writing (bytes),
        or empty without ``--out``.
    """

    def __init__(self, args: argparse.Namespace, config: TrainConfig, config_id: str,
                 results, table: dict, files: dict) -> None:
        self.args, self.config, self.config_id = args, config, config_id
        self.results, self.seeds = results, results.study.seeds
        self.table, self.files = table, files
        self.written = 0  # seeds[:written] are written

    def stored(self, _chunk=None) -> None:
        """A chunk was committed: write the runs now in the store after those written."""
        while self.written < len(self.seeds) and self._write_piece():
            pass

    def finish(self) -> None:
        """Write the runs not written yet; every one must be in the store by now."""
        self.stored()
        assert self.written == len(self.seeds), "the store lacks runs"

    def _write_piece(self) -> bool:
        """Write the stored runs of the next piece up to its first gap; True if it was whole."""
        lo = self.written
        piece = self.seeds[lo:lo + SEEDS_CHUNK]
        part = []
        for run in stored_runs(self.results, self.config, piece):
            if run["seed"] != piece[len(part)]:
                break  # a seed the store lacks yet: the rest waits for its chunk
            part.append(run)
        if part:
            self._write(lo, part)
        return len(part) == len(piece)

    def _write(self, lo: int, part: list[dict]) -> None:
        config, table, files = self.config, self.table, self.files
        chunk = self.seeds[lo:lo + len(part)]
        rows = [run_summary_row(config, r["seed"], r) for r in part]
        for name in table:
            table[name][lo:lo + len(chunk)] = [np.nan if r[name] is None else r[name]
                                               for r in rows]
        header = lo == 0
        if files:
            texts = {"runs.csv": runs_csv_text(rows, header),
                     "learning_curves.csv": columns_csv_text(
                         _curves_columns(chunk, [r["curve"] for r in part]), header),
                     "greedy.csv": columns_csv_text(
                         _greedy_columns(chunk, [r["greedy"] for r in part]), header)}
            for name, text in texts.items():
                files[name].write(text.encode("utf-8"))
        if self.args.jsonl:
            for row, r in zip(rows, part, strict=True):
                print_json(_jsonl_record(config, self.config_id, row, r), indent=None)
            sys.stdout.flush()
        self.written = lo + len(part)


def remove_store(path: Path) -> None:
    """Delete the store at ``path`` with its journal and lock files (after a failed call)."""
    from cartpos.study.store import lock_path

    for p in (path, path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm"),
              lock_path(path)):
        p.unlink(missing_ok=True)


def train_seeds(args: argparse.Namespace, study, engine: str, store_path, on_stored=None):
    """Train every run of the one-cell ``study`` the store lacks, through the study runner.

    ``study`` is :func:`run_seeds`' :func:`cartpos.study.spec.config_study`. Its runs are
    trained chunk by chunk (``--chunk-size`` runs, else as many as the measured pace fits in a few
    seconds: :class:`cartpos.study.runner.ChunkPace`) and written one chunk per transaction,
    so a killed run loses at most its chunks in flight and a rerun resumes.
    """
    from cartpos.study.runner import AUTO, run_study

    size = args.chunk_size or AUTO
    with contextlib.ExitStack() as stack:
        backend = None
        if args.backend == "ray":
            from cartpos.study.ray_backend import RayBackend

            backend = stack.enter_context(RayBackend(args.ray_address,
                                                     log_to_driver=not args.no_progress))
        return run_study(study, store_path, backend=backend, chunk_size=size,
                  progress=not args.no_progress,
                  engine="reference" if engine == "reference" else "auto",
                  say=lambda text: None, on_stored=on_stored)


def run_summary_row(config: TrainConfig, seed: int, run: dict) -> dict:
    """One run of ``--seeds`` as a flat record: seed, work, learning and greedy metrics.

    The greedy rollout's metrics are the ones its store row holds (measured once, by
    :mod:`cartpos.study.measure`), in :func:`cartpos.analysis.metrics.trajectory_metrics`'
    order.
    """
    m = run["metrics"]
    return {"seed": seed, "total_steps": run["steps"], "n_states": run["states"],
            "final_average_reward": float(run["curve"][-1]),
            "converged_after": m["converged_after"], **{k: m[k] for k in TRAJECTORY_KEYS}}


RUNS_COLUMNS: tuple[str, ...] = (
    "seed", "total_steps", "n_states", "final_average_reward", "converged_after", "n_steps",
    "terminated", "settle_step", "settle_time_s", "settle_step_paper", "steady_start",
    "steady_time_s", "steady_period", "steady_width", "distance_to_target", "target_in_range",
    "steady_positions", "total_reward", "peak_acceleration", "control_effort",
)
"""Columns of ``runs.csv``: one row per run (empty cells where a metric is undefined)."""

_INT_COLUMNS = ("seed", "total_steps", "n_states", "converged_after", "n_steps",
                "settle_step", "settle_step_paper", "steady_start", "steady_period")
_BOOL_COLUMNS = ("terminated", "target_in_range")


def _csv_cell(col: str, value) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return ""  # undefined (pandas' missing value)
    if col == "steady_positions":
        return json.dumps(value)
    if col in _INT_COLUMNS or col in _BOOL_COLUMNS:
        return str(value)
    return f"{float(value):.17g}"


def runs_csv_text(rows: list[dict], header: bool = True) -> str:
    """``runs.csv`` rows as CSV text: the bytes :func:`cartpos.infra.io.csv_text` gives their frame.

    Integers as decimals, booleans as ``True``/``False``, floats as ``%.17g``, the steady
    positions as JSON text (quoted), an undefined value as an empty cell; built without
    pandas (``--seeds`` imports none).
    """
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    if header:
        writer.writerow(RUNS_COLUMNS)
    writer.writerows([_csv_cell(c, r[c]) for c in RUNS_COLUMNS] for r in rows)
    return buf.getvalue()


def _curves_columns(seeds, curves: list[np.ndarray]) -> dict[str, np.ndarray]:
    """``learning_curves.csv``'s columns: seed, sample (1-based), average reward."""
    n_samples = len(curves[0])
    return {
        "seed": np.repeat(np.asarray(seeds, dtype=np.int64), n_samples),
        "sample": np.tile(np.arange(1, n_samples + 1, dtype=np.int32), len(curves)),
        "average_reward": np.concatenate(curves),
    }


def _greedy_columns(seeds, greedy: list) -> dict[str, np.ndarray]:
    """``greedy.csv``'s columns: each run's greedy rollout, one row a step (NaN: no action)."""
    sizes = [g.positions.size for g in greedy]
    pad = [np.full(1, np.nan)]
    return {
        "seed": np.repeat(np.asarray(list(seeds), dtype=np.int64), sizes),
        "step": np.concatenate([np.arange(n, dtype=np.int32) for n in sizes]),
        "position": np.concatenate([g.positions for g in greedy]),
        "velocity": np.concatenate([g.velocities for g in greedy]),
        "voltage": np.concatenate([x for g in greedy for x in (g.voltages, *pad)]),
        "reward": np.concatenate([x for g in greedy for x in (g.rewards, *pad)]),
    }


def _jsonl_record(config: TrainConfig, config_id: str, row: dict, run: dict) -> dict:
    g = run["greedy"]
    return {"integrator": config.integrator, "config_id": config_id, **row,
            "learning_curve": run["curve"],
            "greedy": {"positions": g.positions, "velocities": g.velocities,
                       "voltages": g.voltages, "rewards": g.rewards}}


def _greedy(metric: str) -> tuple[str, str]:
    c = criteria.BY_METRIC[metric]
    unit = "" if c.unit == "reward" else c.unit
    return (f"greedy rollout: {c.label.removeprefix('greedy ')}", unit)


SUMMARY_METRICS: dict[str, tuple[str, str]] = {
    "final_average_reward": ("average reward of the last sample", ""),
    "converged_after": ("samples until the learning curve stays final", "samples"),
    "total_reward": _greedy("total_reward"),
    "settle_step": _greedy("settle_step"),
    "steady_start": _greedy("steady_start"),
    "steady_width": _greedy("steady_width"),
    "distance_to_target": _greedy("distance_to_target"),
    "n_states": ("Q-table states", ""),
}
"""Per-run metrics of the ``--seeds`` summary, with their label and unit (``""``: reward units)."""


def median_interval(values, confidence: float = CONFIDENCE) -> dict:
    """Median, its distribution-free interval and the count of the finite ``values``.

    The number of runs may be large (10^5 and more): the interval of a median is the exact
    binomial (order-statistic) interval (:func:`cartpos.analysis.stats.binomial_median`), which
    needs no resampling, so it costs one sort whatever the number of runs and draws no random
    numbers. Its coverage is at least the confidence level; with fewer than 6 finite values no
    interval reaches 95% and none is given.

    Returns
    -------
    dict
        ``median``, ``ci_low``, ``ci_high`` (``None`` when undefined) and ``runs`` (how many
        values were finite: a metric can be undefined for a run, e.g. no steady state).
    """
    e = binomial_median(values, confidence=confidence)
    return {"median": e.value, "ci_low": e.low, "ci_high": e.high, "runs": e.n}


def summarize_runs(table: dict[str, np.ndarray]) -> dict[str, dict]:
    """Summarise every metric of :data:`SUMMARY_METRICS` found in ``table`` (one value a run).

    NaN marks a run on which the metric is undefined; ``runs`` counts the others.
    """
    out = {}
    for name, (label, unit) in SUMMARY_METRICS.items():
        if name in table:
            out[name] = {**median_interval(table[name]), "label": label, "unit": unit}
    return out


def seeds_summary(config: TrainConfig, seeds: range, engine: str, table: dict,
                  files: tuple[str, ...] = SEEDS_FILES) -> dict:
    """The ``--seeds`` summary: integrator, base config, seeds, work, each metric's median [95%].

    ``files`` are the files written in ``--out`` (none without it).
    """
    base = config.to_dict()
    base.pop("seed")
    return {
        "integrator": config.integrator,
        "config": base,
        "engine": engine,
        "seeds": {"first": seeds.start, "last": seeds.stop - 1, "count": len(seeds)},
        "runs": len(seeds),
        "total_steps": int(np.sum(table["total_steps"])),
        "metrics": summarize_runs(table),
        "files": list(files),
    }


def seeds_times(train_s: float, wall_s: float, total_steps: int) -> dict[str, float]:
    """The times of ``--seeds --json``, each named for what it measures.

    Returns
    -------
    dict
        ``train_s`` (s in the study runner and reading the store back: training and storing,
        the engine's load or compile excluded), ``wall_s`` (wall time of the process, s:
        start-up, compile and store included) and ``steps_per_wall_s`` (agent steps per
        second of ``wall_s``: the command's pace, far below the engine's own speed for a few
        short runs, where start-up and compile dominate).
    """
    return {"train_s": train_s, "wall_s": wall_s,
            "steps_per_wall_s": total_steps / max(wall_s, 1e-12)}


def run_seeds(args: argparse.Namespace, config: TrainConfig, seeds: range, engine: str) -> int:
    """Train ``config`` for every seed of ``seeds`` into its store; summarise and save."""
    import tempfile

    n = len(seeds)
    table = {name: np.full(n, np.nan) for name in ("total_steps", *SUMMARY_METRICS)}
    from cartpos.study.results import StudyResults
    from cartpos.study.spec import config_study

    # one study for the runner, the key and the read-back: the store's key is the record id,
    # with a user function's code identity folded in (the chunk size is not part of it)
    study = config_study(SEEDS_STUDY, config, seeds, chunk_size=args.chunk_size or SEEDS_CHUNK)
    config_id = study.cells[0].config_id
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if args.store is not None:
            store_path = Path(args.store)
        elif args.out:
            store_path = Path(args.out) / SEEDS_STORE
        else:
            store_path = Path(stack.enter_context(tempfile.TemporaryDirectory())) / SEEDS_STORE
        fresh = not store_path.exists()
        files = {}
        if args.out:
            stage = stack.enter_context(output_dir(args.out))
            files = {name: stack.enter_context(atomic_file(stage / name))
                     for name in SEEDS_FILES[1:]}
        writer = SeedsWriter(args, config, config_id, StudyResults(study, store_path), table,
                             files)
        try:  # the runs are written as they are stored (JSONL only once all are trained)
            done = train_seeds(args, study, engine, store_path,
                               on_stored=None if args.jsonl else writer.stored)
        except CartposError:  # a run failed its checks: leave no store this call created
            if fresh:
                remove_store(store_path)
            raise
        writer.finish()
        summary = seeds_summary(config, seeds, engine, table,
                                files=SEEDS_FILES if args.out else ())
        if args.out:
            write_json(stage / "runs.json", summary)
    train_s = time.perf_counter() - t0
    wall_s = wall_since(args.t_start)
    pace = summary["total_steps"] / max(wall_s, 1e-12)
    if args.json:
        print_json({**summary, **seeds_times(train_s, wall_s, summary["total_steps"])})
        return 0
    head = (f"trained {reward_label(config.reward)}{_shaping_words(config)} "
            f"{physics_words(config.integrator, config.dt)}"
            f", seeds {seeds.start}:{seeds.stop} ({n:,} runs, engine {engine}): "
            f"{summary['total_steps']:,} steps")
    lines = [head, *summary_lines(summary["metrics"], n),
             f"  time: {train_s:.3g} s training and storing, {wall_s:.3g} s wall (the process: "
             f"start-up and the engine's load or compile included), "
             f"{rate(pace, 'steps per wall second')}: the command's pace, not the engine's "
             "(docs/benchmarks.md)"]
    if args.out:
        lines.append(f"  wrote {args.out}/ ({', '.join(SEEDS_FILES)})")
    if args.out or args.store:
        lines.append(f"  runs in the store {done.store} ({done.new:,} trained now, "
                     f"{n - done.new:,} there before)")
    # the summary is the result, on stdout; with --jsonl stdout holds the runs, so it is a notice
    (sys.stderr if args.jsonl else sys.stdout).write("\n".join(lines) + "\n")
    return 0

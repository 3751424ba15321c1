"""Running a study: plan the missing runs, cut them into chunks, execute, store.

The driver (:func:`run_study`) is the only writer of the store. It asks the store which runs
are done, turns the rest into :class:`Chunk` objects (plain data: configs and what to measure)
and hands them to a backend, which executes chunks and yields their rows in any order; the
driver writes each chunk's rows in one transaction as it arrives.

A chunk's rows depend only on its runs: every run is deterministic from its config and seed
(:func:`execute_chunk`, which trains through :func:`train_configs`, the one way the package
trains a batch of tabular runs), whatever else is in the chunk, so a chunk can be cut, reordered,
retried or run on another machine (:class:`cartpos.study.ray_backend.RayBackend` implements
:class:`Backend` with Ray tasks) and the store ends with the same bytes.
"""

from __future__ import annotations

import contextlib
import itertools
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from cartpos.analysis.criteria import DEFAULT_BAND, DEFAULT_HOLD
from cartpos.errors import ConfigError
from cartpos.infra.resources import usable_cores
from cartpos.learn.engine.batch import check_engine_config
from cartpos.learn.train_config import TrainConfig
from cartpos.rewards import reward_kind
from cartpos.study.deep_runs import DEEP_KIND, execute_deep_chunk, is_deep
from cartpos.study.measure import chunk_rows
from cartpos.study.results import StudyResults
from cartpos.study.spec import Cell, Study
from cartpos.study.store import (
    Row,
    Store,
    check_writer_path,
    open_reader,
    open_writer,
    row_bytes_estimate,
)

REFERENCE_CHUNK = 8
"""Runs per chunk for rewards the compiled engine cannot run (the reference loop is slow)."""

IN_FLIGHT = 2
"""Chunks of the compiled engine held at once (:func:`in_turn`: one training, one stored)."""

AUTO = "auto"
"""``chunk_size`` of :func:`run_study` that sizes the chunks from their measured pace."""


@dataclass
class ChunkPace:
    """Chunk sizes from the measured wall time per run of the chunks done so far.

    The first chunk holds ``first`` runs (as does one planned before any has finished:
    :func:`in_turn` plans a chunk ahead); each later one as many as the pace of all the
    chunks before it (training, measuring and storing, s per run) fits into ``seconds``,
    within ``low .. high`` runs. So a chunk costs about ``seconds`` of wall time whatever a
    run costs: a kill loses about that much work, and the progress bar moves about that often.

    Attributes
    ----------
    seconds : float
        Wall time a chunk aims at, in s.
    first, low, high : int
        Runs of the first chunk; the fewest and most runs of any later one.
    runs : int
        Runs done so far.
    spent : float
        Their wall time, in s.
    """

    seconds: float = 4.0
    first: int = 128
    low: int = 16
    high: int = 512
    runs: int = 0
    spent: float = 0.0

    def record(self, runs: int, seconds: float) -> None:
        """Count a finished chunk of ``runs`` runs that took ``seconds`` (s) of wall time."""
        self.runs += int(runs)
        self.spent += float(seconds)

    def size(self) -> int:
        """Runs of the next chunk."""
        if self.runs == 0 or self.spent <= 0.0:
            return self.first
        per_run = self.spent / self.runs
        return int(min(self.high, max(self.low, round(self.seconds / per_run))))


@dataclass(frozen=True)
class Chunk:
    """A unit of work: runs trained together and written in one transaction.

    Attributes
    ----------
    index : int
        Position in the plan (for messages only; rows do not depend on it).
    configs : tuple of dict
        :meth:`TrainConfig.to_dict` of each run (seed included): plain, picklable data.
    config_ids : tuple of str
        Each run's store key (``record_id()`` of its config with seed 0).
    eval_carts : tuple of (float, float)
        Carts on which each greedy policy is also rolled out.
    engine : str
        ``"compiled"`` or ``"reference"`` (tabular runs), ``"deep"`` (deep runs:
        :mod:`cartpos.study.deep_runs`).
    codes : tuple of (str, str)
        ``(reward, code_id)`` of each user reward of the chunk, as the driver found it
        (:func:`cartpos.rewards.user.code_identity`); the process that trains the chunk
        refuses to train a reward whose code differs (another file on a Ray worker).
    task : (float, int)
        The study's band (m) and hold (steps) of the task criteria
        (:func:`cartpos.study.measure.run_metrics`).
    """

    index: int
    configs: tuple[dict, ...]
    config_ids: tuple[str, ...]
    eval_carts: tuple[tuple[float, float], ...]
    engine: str
    codes: tuple[tuple[str, str], ...] = ()
    task: tuple[float, int] = (DEFAULT_BAND, DEFAULT_HOLD)

    @property
    def work(self) -> int:
        """Upper bound on the chunk's agent steps (sum of each run's budget of steps)."""
        if self.engine == DEEP_KIND:
            return sum(c["total_timesteps"] for c in self.configs)
        return sum(c["samples"] * c["rounds"] * c["steps"] for c in self.configs)

    def __len__(self) -> int:
        return len(self.configs)


def engine_for(config: TrainConfig) -> str:
    """``"compiled"`` if the compiled engine runs ``config``, else ``"reference"``.

    ``"deep"`` for a deep run's config (:mod:`cartpos.study.deep_runs`).
    """
    if is_deep(config):
        return DEEP_KIND
    try:
        check_engine_config(config)
    except ConfigError:
        return "reference"
    return "compiled"


def train_configs(configs: list[TrainConfig], keep_samples=(1,), eval_carts=None,
                  engine: str = "compiled", workers: int | None = None):
    """Train ``configs`` (one protocol) into one :class:`~cartpos.learn.engine.BatchResult`.

    The one place the study trains agents: the compiled :func:`cartpos.learn.engine.train_batch`,
    or for ``engine == "reference"`` the reference loop
    (:func:`cartpos.learn.engine.reference.reference_batch`, over ``workers`` processes); both give
    the same bits.

    Parameters
    ----------
    configs : list of TrainConfig
    keep_samples : sequence of int
        1-based samples whose rounds are kept whole.
    eval_carts : array_like, optional
        ``(n_eval, 2)`` carts ``(alpha, beta)`` on which each greedy policy is also rolled.
    engine : {"compiled", "reference"}
    workers : int, optional
        Processes for the reference loop (default: every usable core). The compiled engine's
        threads follow ``NUMBA_NUM_THREADS``.
    """
    carts = None if eval_carts is None else np.asarray(eval_carts, dtype=float).reshape(-1, 2)
    if engine == "reference":
        from cartpos.learn.engine.reference import reference_batch

        return reference_batch(configs, keep_samples, carts, workers or usable_cores())
    from cartpos.learn.engine import train_batch

    return train_batch(configs, keep_samples=tuple(keep_samples), eval_carts=carts)


def chunk_configs(records: Sequence[dict]) -> list[TrainConfig]:
    """The :class:`TrainConfig` of each record of a chunk (:meth:`TrainConfig.from_dict`).

    A record equal to the one before it but for its seed (a cell's runs) is that config
    :meth:`~TrainConfig.with_seed` its seed: the same config, without checking again what
    the seed leaves alone.
    """
    out: list[TrainConfig] = []
    rest: dict | None = None
    for record in records:
        others = {k: v for k, v in record.items() if k != "seed"} \
            if isinstance(record, dict) else None
        if out and others is not None and others == rest:
            out.append(out[-1].with_seed(record.get("seed", 0)))
        else:
            out.append(TrainConfig.from_dict(record))
            rest = others
    return out


def execute_chunk(chunk: Chunk, workers: int | None = None) -> list[Row]:
    """Train every run of ``chunk`` and measure it into store rows (pure: same chunk, same rows).

    :func:`measure_chunk` of :func:`chunk_batch`, or a deep chunk's own execution.

    Parameters
    ----------
    chunk : Chunk
    workers : int, optional
        Processes for the reference loop (default: every core; a Ray task passes the CPUs
        it holds), see :func:`train_configs`.
    """
    if chunk.engine == DEEP_KIND:
        return execute_deep_chunk(chunk)
    return measure_chunk(chunk, chunk_batch(chunk, workers))


def has_user_functions(chunk: Chunk) -> bool:
    """Whether any run of ``chunk`` (a tabular one) has a user function for its reward."""
    return any(reward_kind(c["reward"]) == "function" for c in chunk.configs)


def chunk_batch(chunk: Chunk, workers: int | None = None):
    """Train every run of the tabular ``chunk``: its :class:`~cartpos.learn.engine.BatchResult`.

    The half of :func:`execute_chunk` before measuring. A user reward's code is checked
    against the driver's first, its prints go to stderr, and the global random state is
    checked before and after (:mod:`cartpos.rewards.rng_guard`).
    """
    from cartpos.rewards.rng_guard import check_rng
    from cartpos.rewards.user import user_stdout_fd

    configs = chunk_configs(chunk.configs)
    users = has_user_functions(chunk)
    if chunk.codes:
        check_codes(chunk.codes)
    check_rng("a user reward imported before this chunk")
    with user_stdout_fd() if users else contextlib.nullcontext():  # user prints to stderr
        batch = train_configs(configs, (1,), chunk.eval_carts, chunk.engine, workers)
    if users:  # a user reward's calls: rows drawn with other machinery are never stored
        check_rng("a user reward called while training a chunk")
    return batch


def measure_chunk(chunk: Chunk, batch) -> list[Row]:
    """The store rows of the trained tabular ``chunk``.

    :func:`cartpos.study.measure.chunk_rows` of its runs, with its band and hold.
    """
    return chunk_rows(batch, chunk.configs, chunk.config_ids, *chunk.task)


def overlaps(chunk: Chunk) -> bool:
    """Whether :func:`in_turn` trains ``chunk`` on its worker thread, beside the caller.

    Chunks of the compiled engine without user functions: a user function's prints are
    redirected and the global random state checked for the whole process, so those chunks
    (and the reference loop's, which has processes of its own, and deep ones) run alone.
    """
    return chunk.engine == "compiled" and not has_user_functions(chunk)


def in_turn(chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, list[Row]]]:
    """Execute ``chunks`` in this process, in order, yielding each chunk's rows.

    A chunk that :func:`overlaps` trains on one worker thread (the compiled engine releases
    the GIL) while this thread measures the chunk before it and the caller stores those rows,
    so the cores keep training through the measuring and the storing. At most two chunks
    are in flight (:data:`IN_FLIGHT`); a chunk whose training fails raises here, after
    every chunk before it was yielded and before the next one starts. The rows are the
    same as :func:`execute_chunk`'s, one chunk at a time.
    """
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1, thread_name_prefix="cartpos-train") as pool:
        ahead = None  # (chunk, future of its BatchResult): training on the worker
        for chunk in chunks:
            trained = None if ahead is None else (ahead[0], ahead[1].result())
            ahead = None
            if overlaps(chunk):
                ahead = (chunk, pool.submit(chunk_batch, chunk))
            if trained is not None:
                yield trained[0], measure_chunk(*trained)
            if ahead is None:
                yield chunk, execute_chunk(chunk)
        if ahead is not None:
            yield ahead[0], measure_chunk(ahead[0], ahead[1].result())


def check_codes(codes: Iterable[tuple[str, str]]) -> None:
    """Refuse to train a user reward whose code here is not the code the driver keyed.

    Raises
    ------
    RewardError
        Naming the reward and both code ids.
    """
    from cartpos.errors import RewardError
    from cartpos.study.spec import reward_identity

    for reward, code_id in codes:
        here = reward_identity(reward)
        if here is not None and here["code_id"] != code_id:
            raise RewardError(
                f"reward {reward!r} here ({here['file']}) is not the code the study was "
                f"planned with (code {here['code_id']}, planned {code_id}); give every "
                "worker the same module")


class Backend(Protocol):
    """Executes chunks; yields ``(chunk, rows)`` as each finishes, in any order."""

    name: str

    def prepare(self, study: Study, engine: str, say: Callable[[str], None]) -> float:
        """Get ready to run ``study`` (before the progress bar); returns the warm-up seconds."""

    def run(self, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, list[Row]]]:
        """Execute ``chunks``."""

    def progress_note(self) -> str:
        """Extra text for the progress bar (for example the nodes in use), or ``""``."""


class LocalBackend:
    """Executes chunks on this machine, in this process or in worker processes.

    With ``workers = 1`` (the default) chunks run one after another here (:func:`in_turn`:
    the next one trains while the last is measured and stored), and the compiled engine uses
    every core; with more, ``workers`` spawned processes run one chunk each at a
    time (deep runs train on one core each).
    """

    name = "local"

    def __init__(self, workers: int = 1):
        if isinstance(workers, bool) or int(workers) != workers or workers < 1:
            raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = int(workers)

    def prepare(self, study: Study, engine: str, say: Callable[[str], None]) -> float:
        """Load (or compile) the engine in this process, see :func:`warm_up`."""
        return warm_up(study, say) if engine != "reference" else 0.0

    def run(self, chunks: Iterable[Chunk]) -> Iterator[tuple[Chunk, list[Row]]]:
        """Execute ``chunks``: in order, or as the worker processes finish them."""
        if self.workers == 1:
            yield from in_turn(chunks)
            return
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        todo = iter(chunks)
        with ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn")) as pool:
            pending = {pool.submit(execute_chunk, c): c
                       for c in itertools.islice(todo, self.workers)}
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    chunk = pending.pop(future)
                    rows = future.result()
                    following = next(todo, None)
                    if following is not None:
                        pending[pool.submit(execute_chunk, following)] = following
                    yield chunk, rows

    def progress_note(self) -> str:
        """Nothing to add: one process on this machine."""
        return ""


def _done(store: Store | None, cell: Cell, seeds: range) -> set[int]:
    return set() if store is None else store.done_seeds(cell.config_id, seeds)


def _budget(config) -> int:
    """Agent steps a run may take: ``max_steps``, or a deep run's ``total_timesteps``."""
    return config.total_timesteps if is_deep(config) else config.max_steps


def count_missing(study: Study, store: Store | None) -> tuple[int, int]:
    """Number of missing runs and their work (sum of ``max_steps``)."""
    runs = work = 0
    for cell in study.cells:
        n = len(study.seeds) - len(_done(store, cell, study.seeds))
        runs += n
        work += n * _budget(cell.config)
    return runs, work


def plan_chunks(study: Study, store: Store | None = None, chunk_size: int | None = None,
                engine: str = "auto", pace: ChunkPace | None = None) -> Iterator[Chunk]:
    """Cut the runs the store lacks into chunks, lazily (memory: one chunk at a time).

    Runs are taken cell by cell (the file's order), seeds in order; a chunk holds runs of
    one protocol (``samples``, ``rounds``, ``steps``) and one engine, so a change of either
    between cells closes it early.

    Parameters
    ----------
    study : Study
    store : Store, optional
        Which runs are done (``None``: none).
    chunk_size : int, optional
        Runs per chunk (default ``study.chunk_size``; at most :data:`REFERENCE_CHUNK` for the
        reference loop).
    engine : {"auto", "reference"}
        ``reference`` forces the plain-Python loop for every run.
    pace : ChunkPace, optional
        Sizes the compiled engine's chunks instead of ``chunk_size`` (read as each chunk
        starts, so the runs timed so far decide it).
    """
    size = int(chunk_size or study.chunk_size)
    if size < 1:
        raise ConfigError(f"chunk size must be >= 1, got {chunk_size!r}")
    index = 0
    pending: list[tuple[dict, str]] = []
    key = None

    def chunk(eng: str) -> Chunk:
        return Chunk(index, tuple(c for c, _ in pending), tuple(i for _, i in pending),
                     study.eval_carts, eng,
                     tuple(x for x in codes if x[0] in {c["reward"] for c, _ in pending}),
                     (float(study.band), int(study.hold)))

    codes = tuple(dict.fromkeys((c.config.reward, c.reward_identity["code_id"])
                                for c in study.cells if c.reward_identity is not None))

    for cell in study.cells:
        c = cell.config
        eng = engine_for(c)
        if engine == "reference" and eng != DEEP_KIND:
            eng = "reference"
        cell_key = (eng,) if eng == DEEP_KIND else (eng, c.samples, c.rounds, c.steps)
        if pending and cell_key != key:
            yield chunk(key[0])
            index, pending = index + 1, []
        key = cell_key
        base, cid = c.to_dict(), cell.config_id
        done = _done(store, cell, study.seeds)
        for seed in study.seeds:
            if seed in done:
                continue
            if not pending:
                limit = (pace.size() if pace is not None and eng == "compiled" else
                         size if eng != "reference" else min(size, REFERENCE_CHUNK))
            pending.append(({**base, "seed": seed}, cid))
            if len(pending) == limit:
                yield chunk(eng)
                index, pending = index + 1, []
    if pending:
        yield chunk(key[0])


def compiled_rewards(study: Study) -> list[str]:
    """The reward specs of the cells of ``study`` that train in the compiled engine."""
    return [c.config.reward for c in study.cells if engine_for(c.config) == "compiled"]


def uses_programs(rewards: Iterable[str]) -> bool:
    """Whether any of these reward specs is an expression (the engine's program kernels)."""
    return any(reward_kind(r) == "expression" for r in rewards)


def load_engine(programs: bool = False) -> float:
    """Load (or compile, on first use) the compiled engine in this process; returns seconds.

    :func:`cartpos.learn.engine.ensure_compiled` loads the training kernels (with their
    specialisation for reward expressions if ``programs``), saying so on stderr only when it
    compiles; one tiny run then loads the rest from numba's cache. Later calls in the same
    process cost about a millisecond.
    """
    from cartpos.learn.engine import ensure_compiled, train_batch

    t0 = time.perf_counter()
    ensure_compiled(programs=programs)
    train_batch([TrainConfig(samples=1, rounds=1, steps=2)], keep_samples=(1,),
                eval_carts=np.array([[-1.0, 10.0]]))
    return time.perf_counter() - t0


def warm_up(study: Study, say: Callable[[str], None]) -> float:
    """Load (or compile, on first use) the compiled engine before any progress bar starts.

    Returns the seconds it took. Does nothing if no cell needs the engine.
    """
    rewards = compiled_rewards(study)
    if not rewards:
        return 0.0
    say("cartpos study: loading the training engine ...")
    dt = load_engine(uses_programs(rewards))
    say(f"cartpos study: engine ready in {dt:.1f} s")
    return dt


class Progress:
    """Progress of a study run on stderr: runs done / total, runs/s, ETA weighted by work.

    The bar advances by each chunk's work (its runs' ``max_steps``), so the ETA weighs long
    and short runs correctly; the counts beside it are runs. A thread keeps it alive through
    a long chunk: on a terminal it refreshes the bar; elsewhere (a CI log) the bar gives way
    to a timestamped line every :data:`cartpos.infra.heartbeat.LINE_EVERY_S`.
    """

    def __init__(self, runs: int, work: int, show: bool,
                 note: Callable[[], str] | None = None):
        import threading

        from tqdm import tqdm

        from cartpos.infra.heartbeat import bar_fits, spoke

        if show:
            spoke()
        self.note = note
        self.runs = runs
        self.work = work
        self.done = 0
        self.done_work = 0
        self.t0 = time.perf_counter()
        self.lines = show and not bar_fits()
        self.bar = tqdm(total=work, file=sys.stderr, disable=not show or self.lines,
                        desc="training", dynamic_ncols=True, unit="step", unit_scale=True,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| "
                                   "[{elapsed}<{remaining}{postfix}]")
        self._stop = threading.Event()
        self._thread = (threading.Thread(target=self._beat, name="cartpos-training", daemon=True)
                        if show else None)
        self._post()
        if self._thread is not None:
            self._thread.start()

    def line(self, final: bool = False) -> str:
        """The progress in words: share of the work, runs, elapsed, time left (or the total).

        The backend's note (a Ray cluster's nodes) stands beside the runs, as in the bar.
        """
        from cartpos.infra.heartbeat import seconds_words

        el = time.perf_counter() - self.t0
        share = self.done_work / self.work if self.work else 1.0
        extra = self.note() if self.note is not None else ""  # e.g. the Ray nodes
        head = (f"training: {100 * share:3.0f}% ({self.done:,}/{self.runs:,} runs"
                + (f", {extra}" if extra else "") + ")")
        if final:
            return f"{head} in {seconds_words(el)}"
        left = el * (1 - share) / share if share > 0 else None
        return (f"{head}, {seconds_words(el)} so far"
                + ("" if left is None else f", about {seconds_words(left)} left"))

    def _beat(self) -> None:
        from cartpos.infra import heartbeat

        every = heartbeat.LINE_EVERY_S if self.lines else heartbeat.TTY_EVERY_S
        while not self._stop.wait(every):
            try:
                if self.lines:
                    heartbeat.notice(self.line())
                else:
                    self.bar.refresh()
            except (OSError, ValueError):  # stderr went away
                return

    def _post(self) -> None:
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 and self.done else 0.0
        extra = self.note() if self.note is not None else ""
        self.bar.set_postfix_str(f"{self.done}/{self.runs} runs, {rate:.0f} runs/s"
                                 + (f", {extra}" if extra else ""), refresh=False)

    def update(self, chunk: Chunk) -> None:
        """Count one finished chunk."""
        self.done += len(chunk)
        self.done_work += chunk.work
        self._post()
        self.bar.update(chunk.work)

    def close(self) -> None:
        """Close the bar (in line mode: one last line with the total)."""
        from cartpos.infra import heartbeat

        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self.bar.close()
        if self.lines and sys.exc_info()[0] is None:
            heartbeat.notice(self.line(final=True))


def check_size(study: Study, store: Store | None, store_path: Path,
               chunk_size: int | None = None, engine: str = "auto") -> tuple[int, int]:
    """Refuse a run whose missing runs cannot fit: memory of a chunk, disk of the store.

    Counts the runs ``store`` lacks (all, without a store), estimates the store's growth
    (:func:`cartpos.study.store.row_bytes_estimate` per run) against the free disk of its
    folder, and the memory of the largest chunk (:func:`cartpos.infra.resources.train_memory` for
    the chunk's runs, plus their rows; :data:`IN_FLIGHT` chunks of the compiled engine) against
    the available memory. Nothing is created.

    Returns
    -------
    (int, int)
        Missing runs and their work (as :func:`count_missing`).

    Raises
    ------
    cartpos.infra.resources.ResourceError
        Naming the study, the estimate and what is available.
    """
    from cartpos.infra.resources import check_disk, check_memory, train_memory, usable_cores

    size = int(chunk_size or study.chunk_size)
    n_eval = len(study.eval_carts)
    runs = work = 0
    disk = 0.0
    memory = 0.0
    worst = None
    for cell in study.cells:
        c = cell.config
        n = len(study.seeds) - len(_done(store, cell, study.seeds))
        if n <= 0:
            continue
        runs += n
        work += n * _budget(c)
        if is_deep(c):  # a deep run: its memory is torch's, not sized here
            continue
        row = row_bytes_estimate(c.samples, c.rounds, c.steps, n_eval)
        disk += n * row
        eng = "reference" if engine == "reference" else engine_for(c)
        chunk = min(n, size if eng == "compiled" else min(size, REFERENCE_CHUNK))
        if eng == "compiled":  # one chunk trains while the one before is measured, stored
            chunk = min(n, IN_FLIGHT * chunk)
        need = train_memory(c, "compiled" if eng == "compiled" else "reference",
                            runs=max(2, chunk), chunk=chunk,  # a study keeps sample 1 only
                            threads=usable_cores()) + chunk * 4 * row
        if need > memory:
            memory, worst = need, cell
    what = f"study run {study.name} ({runs:,} missing runs)"
    if worst is not None:
        check_memory(memory, f"{what}: a chunk of runs of {worst.arm!r}",
                     "lower steps, samples or rounds, or --chunk-size")
    if runs:
        check_disk(store_path.parent, disk, f"{what} into its store",
                   "free some space, lower --seeds, or give a --store on a larger disk")
    return runs, work


def _record_codes(study: Study, store: Store, say: Callable[[str], None]) -> None:
    """Record each user reward's code identity, and say when it changed since stored runs."""
    from cartpos.rewards.user import describe_change

    cells = [c for c in study.cells if c.reward_identity is not None]
    if not cells:
        return
    old = store.code_records()
    counts = store.counts() if old else {}
    for cell in cells:
        ident = {**cell.reward_identity, "record_id": cell.config.record_id()}
        for cid, rec in old.items():
            if cid != cell.config_id and rec.get("record_id") == ident["record_id"] \
                    and counts.get(cid):
                say(f"cartpos study: reward {cell.config.reward!r} of {cell.arm!r} changed "
                    f"since its {counts[cid]} stored runs ({describe_change(rec, ident)}); "
                    f"its runs are trained again under config {cell.config_id}, the old ones "
                    f"(config {cid}) stay in the store and are never mixed in")
        store.record_code(cell.config_id, ident)


RunSummary = StudyResults
"""The former name of what :func:`run_study` returns (:class:`StudyResults`)."""


def run_study(study: Study, store_path: Path | str, *, backend: Backend | None = None,
              chunk_size: int | str | None = None, progress: bool = True,
              engine: str = "auto", say: Callable[[str], None] | None = None,
              on_stored: Callable[[Chunk], None] | None = None) -> StudyResults:
    """Run every missing run of ``study`` into the store at ``store_path``.

    Parameters
    ----------
    study : Study
    store_path : path
        The SQLite store (created if missing; refused if another process writes it).
    backend : Backend, optional
        Default :class:`LocalBackend`; :class:`cartpos.study.ray_backend.RayBackend` runs the
        chunks on a Ray cluster.
    chunk_size : int or "auto", optional
        Overrides ``study.chunk_size``; :data:`AUTO` sizes the compiled engine's chunks from
        their measured wall time per run (:class:`ChunkPace`).
    progress : bool
        Show the compile stage and a progress bar on stderr.
    engine : {"auto", "reference"}
        ``reference`` trains every run with the plain-Python loop (tests, checks).
    say : callable, optional
        Where stage messages go (default stderr when ``progress``).
    on_stored : callable, optional
        Called with each chunk once its rows are committed (a reader of the store sees them),
        on this thread, while the backend trains the next one.

    Returns
    -------
    StudyResults
        The handle of the study's stored runs (:mod:`cartpos.study.results`), with what the
        call trained.
    """
    t0 = time.perf_counter()
    backend = backend or LocalBackend()
    if say is None:
        from cartpos.infra.heartbeat import notice

        say = notice if progress else (lambda s: None)
    pace = ChunkPace() if chunk_size == AUTO else None
    store_path = Path(store_path)
    check_writer_path(store_path)
    before = open_reader(store_path, study)  # checked: sound, ours, this study's
    try:
        if pace is not None:  # its largest chunk, if the memory holds it, else the study's
            from cartpos.infra.resources import ResourceError

            try:
                check_size(study, before, store_path, pace.high, engine)
            except ResourceError:
                pace.high = int(study.chunk_size)
                pace.first, pace.low = min(pace.first, pace.high), min(pace.low, pace.high)
            chunk_size = pace.high
        missing, _ = check_size(study, before, store_path, chunk_size, engine)
    finally:
        if before is not None:
            before.close()
    if missing:
        trial_calls(study)
    with open_writer(store_path, study.name) as store:
        store.check_study(study)
        _record_codes(study, store, lambda s: sys.stderr.write(s + "\n"))
        new, work = count_missing(study, store)
        warm = backend.prepare(study, engine, say) if new else 0.0
        bar = Progress(new, work, progress and bool(new), backend.progress_note)
        n_chunks = 0
        last = time.perf_counter()
        try:
            for chunk, rows in backend.run(plan_chunks(study, store, chunk_size, engine, pace)):
                assert len(rows) == len(chunk), "a backend must return one row per run"
                store.write_rows(rows)
                bar.update(chunk)
                n_chunks += 1
                if on_stored is not None:
                    on_stored(chunk)
                if pace is not None:
                    now = time.perf_counter()
                    pace.record(len(chunk), now - last)
                    last = now
        finally:
            bar.close()
    return StudyResults(study, store_path, study.n_runs, new, n_chunks,
                        time.perf_counter() - t0, warm)


def trial_calls(study: Study) -> None:
    """Call each user reward of ``study`` once before the store is opened.

    :func:`cartpos.rewards.trial_call` on each cell's first step: a reward that raises or
    returns a non-number is refused in one line before anything is created.
    """
    from cartpos.rewards import trial_call

    seen = set()
    for cell in study.cells:
        c = cell.config
        key = (c.reward, c.integrator, c.voltages[0], c.x0, c.v0, c.alpha, c.beta, c.dt)
        if cell.reward_identity is None or key in seen:
            continue
        seen.add(key)
        trial_call(c.reward, c.cart, c.integrator, c.voltages[0])

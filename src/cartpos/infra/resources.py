"""Memory and disk a command needs, estimated before it starts, against what the machine has.

A command that cannot fit is refused at once with one line that gives the estimate, instead of
growing until it ends in a ``MemoryError`` (or the kernel's OOM killer) after minutes of work.

The estimates count the large arrays and tables a command allocates (from the sizes of its
configuration; see each function) and leave out the interpreter and the libraries, which the
margin covers: a command may use at most :data:`MEMORY_FRACTION` of the memory the kernel
reports available (``MemAvailable`` of ``/proc/meminfo``) when it starts. The environment
variable :data:`MEMORY_ENV` (for example ``CARTPOS_MEMORY_LIMIT=2G``) sets the available
memory instead, to keep cartpos within a share of a machine.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from cartpos.errors import CartposError

MEMORY_FRACTION = 0.8
"""Share of the available memory a command may plan to use."""

MEMORY_ENV = "CARTPOS_MEMORY_LIMIT"
"""Environment variable overriding the available memory (bytes, or with a K/M/G/T suffix)."""

DISK_FRACTION = 0.9
"""Share of the free disk space of ``--out``'s file system a command may plan to fill."""

_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


class ResourceError(CartposError):
    """A command would need more memory or disk than the machine has."""


def usable_cores() -> int:
    """Number of CPUs this process may run on (its affinity set; at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def parse_size(text: str) -> int:
    """Parse ``"2G"``, ``"512M"``, ``"1.5T"`` or ``"1e9"`` (bytes) into bytes (binary units)."""
    m = re.fullmatch(r"\s*([0-9.eE+]+)\s*([KMGT]?)i?B?\s*", str(text), re.IGNORECASE)
    try:
        value = float(m.group(1)) * _UNITS[m.group(2).upper()] if m else math.nan
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ResourceError(f"{MEMORY_ENV} must be a size like 2G or 512M, got {text!r}")
    return int(value)


def available_memory() -> int | None:
    """Memory available to a new command, in bytes, or ``None`` if the system does not say.

    :data:`MEMORY_ENV` if set, else ``MemAvailable`` from ``/proc/meminfo``, else the free
    physical pages (``sysconf``).
    """
    env = os.environ.get(MEMORY_ENV)
    if env:
        return parse_size(env)
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):  # pragma: no cover - exotic platforms
        return None


def fmt_bytes(n: float) -> str:
    """``n`` bytes in words: ``"512 B"``, ``"3.4 MB"``, ``"1.2 GB"``, ``"2e+06 EB"``."""
    if not math.isfinite(n):
        return "an unbounded amount"
    for unit, size in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6),
                       ("kB", 1e3)):
        if n >= size:
            v = n / size
            return f"{v:.3g} {unit}" if v < 1e4 else f"{v:.2g} {unit}"
    return f"{int(n)} B"


def check_memory(need: float, what: str, hint: str = "") -> None:
    """Refuse a command whose estimated memory ``need`` (bytes) cannot fit.

    Parameters
    ----------
    need : float
        Estimated peak memory of the command's data, in bytes.
    what : str
        What needs it, for the message (for example ``"train --seeds 0:200000"``).
    hint : str
        What the user can change, appended to the message.

    Raises
    ------
    ResourceError
        If ``need`` exceeds :data:`MEMORY_FRACTION` of :func:`available_memory`.
    """
    avail = available_memory()
    if avail is None:
        return
    if need > MEMORY_FRACTION * avail:
        raise ResourceError(
            f"{what} needs about {fmt_bytes(need)} of memory, more than the "
            f"{MEMORY_FRACTION:.0%} of the {fmt_bytes(avail)} available that cartpos plans "
            f"to use{'; ' + hint if hint else ''}"
        )


def check_disk(folder: Path | str, need: float, what: str, hint: str = "") -> None:
    """Refuse a command whose outputs (``need`` bytes) cannot fit on ``folder``'s disk."""
    p = Path(os.path.abspath(folder))
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        st = os.statvfs(p)
    except OSError:  # pragma: no cover - nothing to check against
        return
    if st.f_blocks == 0:
        return  # a pseudo file system (/proc): writing there fails on its own
    free = st.f_bavail * st.f_frsize
    if need > DISK_FRACTION * free:
        raise ResourceError(
            f"{what} writes about {fmt_bytes(need)}, more than the {fmt_bytes(free)} free "
            f"on the disk of {str(folder)!r}{'; ' + hint if hint else ''}"
        )


# ---------------------------------------------------------------------- estimates
# Sizes in bytes of what the commands allocate. Python floats in lists cost a pointer and a
# float object (8 + 24 bytes); pandas frames and CSV text cost about what the comments say.
F8 = 8
PY_FLOAT = 32
CSV_ROW = 120
"""Bytes of one row of a trajectory CSV (six columns at ``%.17g``), text plus frame."""


def exploration_steps(config) -> int:
    """Global steps at which epsilon can be positive (the random draws a run holds)."""
    if config.schedule in ("lin", "linear"):
        return min(config.max_steps, config.n_train + 1)
    return config.max_steps


def common_step(voltages) -> float | None:
    """The step ``s`` if every voltage is an integer multiple of one ``s > 0``, else ``None``."""
    v = np.sort(np.asarray(voltages, dtype=float))
    s = float(np.min(np.diff(v)))
    if not s > 0:
        return None
    k = v / s
    return s if bool(np.all(np.abs(k - np.round(k)) < 1e-9 * np.maximum(1.0, np.abs(k)))) \
        else None


def state_bound(config, step: float | None = None) -> int:
    """Upper bound on the Q-table rows of a run.

    At most one new state per step (``max_steps + 1``). Fewer when the states are discrete:
    position bins give at most ``(x_max - x_min) / W + 2`` keys; under ``paper-code`` with
    ``alpha = -1`` the velocity forgets its past (``v' = beta V``), so with a voltage grid of
    step ``s`` (``step``, else found from ``config.voltages``) every position lies on the
    lattice ``x0 + dt beta s k`` and at most ``(x_max - x_min) / (dt beta s) + 1`` positions
    lie on the track (16 for the paper's cart).
    """
    rows = config.max_steps + 1
    k = config.keying
    if k.use_velocity:
        return rows
    if k.kind == "bins":
        return min(rows, math.floor((config.x_max - config.x_min) / k.width) + 2)
    step = common_step(config.voltages) if step is None else step
    if config.integrator == "paper-code" and config.alpha == -1.0 and step:
        spacing = config.dt * config.beta * step
        return min(rows, math.floor((config.x_max - config.x_min) / spacing) + 1)
    return rows


def q_table_bytes(config, engine: str, voltages: tuple[float, float | None] | None = None
                  ) -> float:
    """Peak bytes of one run's Q-table, its index and its final copy.

    The compiled engine keeps ``8 n_actions + 72`` bytes per row (Q values, keys, row caches,
    hash slots at load 1/2) for ``rows + steps + 1`` rows, grown by doubling (so up to twice
    that); the reference keeps a Python list of floats per row and a ``dict`` entry. Both
    copy the table into an array at the end. ``voltages`` gives ``(count, grid step)`` of a
    voltage set not built yet (default: ``config.voltages``).
    """
    na, step = (len(config.voltages), None) if voltages is None else voltages
    rows = state_bound(config, step)
    final = rows * (F8 * na + 16)
    if engine == "compiled":
        return 2 * (rows + config.steps + 1) * (F8 * na + 72) + final
    return rows * (PY_FLOAT * na + 250) + final


def train_memory(config, engine: str, *, runs: int = 1, chunk: int = 1, threads: int = 1,
                 out: bool = False, voltages: tuple[float, float | None] | None = None
                 ) -> float:
    """Estimated peak memory of ``cartpos train`` (one run, or ``runs`` seeds in chunks).

    Parameters
    ----------
    config : TrainConfig
        The run (for ``--seeds``: the first seed's; the others differ only in the seed).
    engine : {"compiled", "reference"}
        The engine.
    runs : int
        Number of seeds (1 for ``--seed``).
    chunk : int
        Runs trained per engine call with ``--seeds`` (their per-run arrays are held at once).
    threads : int
        Parallel workers of the compiled engine (each holds one Q-table workspace).
    out : bool
        Whether ``--out`` is written (single run: its trajectory CSV is streamed in chunks).
    voltages : (float, float or None), optional
        ``(count, grid step)`` of the voltage set, to size a set before it is built (a set of
        10^7 voltages takes many seconds to build); default ``config.voltages``.

    Returns
    -------
    float
        Bytes.

    Notes
    -----
    One run holds every round's trajectory (``24 (steps + 1)`` bytes per round: positions,
    velocities, voltages) plus its round totals and lengths, the epsilon schedule (evaluated
    over every step of the run by the reference) and the exploration draws (20 bytes per
    step at which epsilon is positive), and its Q-table (:func:`q_table_bytes`). With
    ``--seeds`` the rounds' trajectories are not kept: each run of a chunk holds its round
    totals, draws and greedy rollout, every worker one Q-table, and every run of the whole
    call 200 bytes of summary numbers.
    """
    S, R, T = config.samples, config.rounds, config.steps
    rounds = S * R
    n_eps = exploration_steps(config)
    draws = 20 * n_eps
    q_table = q_table_bytes(config, engine, voltages)
    if runs == 1:
        schedule = 17 * (config.max_steps if engine == "reference" else n_eps)
        lists = (72 * n_eps) if engine == "reference" else 0  # reference: draws as lists
        need = 24 * rounds * (T + 1) + 12 * rounds + schedule + draws + lists + q_table
        if out:
            need += 64 * rounds + min(rounds, 5000) * (T + 1) * CSV_ROW  # frames per chunk
        return need
    per_run = 12 * rounds + 4 * n_eps + 64 * (T + 1) + PY_FLOAT * S + (S + T + 1) * CSV_ROW
    workers = threads if engine == "compiled" else 1
    return min(chunk, runs) * per_run + workers * (q_table + draws) + 17 * n_eps + 200 * runs


def train_disk(config, *, runs: int = 1) -> int:
    """Estimated bytes ``cartpos train --out`` writes (the CSVs dominate)."""
    S, R, T = config.samples, config.rounds, config.steps
    if runs == 1:
        return int(S * R * (T + 1) * 70 + S * R * 40)
    return int(runs * (S * 40 + (T + 1) * 100 + 600))


STUDY_CHUNK = 256
"""Runs a study trains at once (``cartpos.study``'s chunk; each is written to the store)."""

STUDY_RUN_BYTES = 32 * 1024
"""Bytes a report keeps per run of the study (measured: ``reproduce --seeds 1000``, 9000
runs, peaked at 583 MiB, about 300 MiB of it the interpreter and libraries)."""


def study_memory(runs: int, samples: int, rounds: int, steps: int, kept: int) -> int:
    """Estimated peak memory of ``cartpos reproduce``: one chunk of training, the report's runs.

    Training holds :data:`STUDY_CHUNK` runs at a time, each with its round totals and lengths
    (12 bytes a round) and its kept samples' trajectories (``24 (steps + 1)`` bytes a round of
    each); the report then keeps :data:`STUDY_RUN_BYTES` per run.
    """
    per_chunk_run = 12 * samples * rounds + 24 * kept * rounds * (steps + 1)
    return int(min(runs, STUDY_CHUNK) * per_chunk_run + runs * STUDY_RUN_BYTES)


def rollout_memory(steps: int, json_output: bool) -> int:
    """Estimated peak memory of one controller rollout of ``steps`` steps (``cartpos control``).

    Four Python lists of floats (positions, velocities, voltages, rewards: 32 bytes an entry)
    become four arrays (8 bytes an entry); the metrics scan the positions a few times
    (``steady_state`` takes differences per period, 24 bytes a step); ``--json`` turns three
    arrays back into lists, copies them JSON-ready and encodes them with an indent, which
    holds every number's text as a separate string until the output is joined (about 170
    bytes a number). Measured: 156 bytes a step without ``--json``, 505 with it.
    """
    n = int(steps) + 1
    need = 4 * PY_FLOAT * n + 4 * F8 * n + 24 * n
    if json_output:
        need += 3 * 170 * n
    return int(need)

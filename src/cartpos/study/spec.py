"""Study files: a named grid of Q-learning runs over seeds, read from TOML.

A study file names its arms, a seed range and a grid over any
:class:`~cartpos.learn.train_config.TrainConfig` field; every arm is crossed with every grid point
and trained for every seed. Example (``studies/paper.toml`` is the paper's study)::

    name = "paper"                      # letters, digits, "-", "_", "."; names the store
    title = "R1-R3 under three integrators"
    seeds = "0:1000"                    # seeds A .. B-1
    strata = []                         # grid keys whose values are strata, not arms

    [base]                              # fields shared by every arm (default: the paper's)
    lr = 0.05

    [grid]                              # every combination is run for every arm
    integrator = ["paper-code", "euler", "exact"]

    [[arm]]                             # a named arm: its fields override [base]
    name = "R1"
    reward = "quadratic"                # or reward_expr = "-(x_next - r)**2 - 0.1*V**2"
    dt = 0.2
    exit_within = 10                    # report option: sample 1's exits within 10 steps

    [measure]                           # what the runner measures besides the greedy rollout
    eval_carts = [[-1.01, 10.0]]        # (alpha 1/s, beta m/(s^2 V)): greedy policy re-run
    # eval_grid = {alphas = [...], betas = [...]}  # or every (alpha, beta) of a grid, after
    #                                              # eval_carts, alpha-major
    exit_within = 50                    # default of the arms' exit_within (steps)
    band = 1.0                          # the task's band r +- band (m; default 1, the paper's)
    hold = 10                           # a success lies in the band for the last 10 steps

Arms and labels
---------------
The comparison units ("arms" of the report) are the named arms crossed with the grid keys that
are not ``strata``; a key listed in ``strata`` (for example ``integrator``) makes each arm's runs
fall into strata that the report's stratified bootstrap resamples separately. An arm's label is
its name followed by its grid values (``"R1 · paper-code"``, ``"lr=0.1 · gamma=0.9"``); a grid key
with one value is left out of labels. Each (arm, stratum) is one *cell*: one config, all seeds.

Errors
------
Every problem (unknown key, bad type or value, empty grid, reversed seed range, a reward that
cannot be loaded, duplicate labels or configs) raises :class:`StudyError` with one line naming
the file, where in it, and the bad value.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

from cartpos.analysis.criteria import DEFAULT_BAND, DEFAULT_HOLD
from cartpos.core.dynamics import CartParams, check_stable
from cartpos.core.validate import FIELDS, seed_range
from cartpos.errors import CartposError, ConfigError
from cartpos.learn.train_config import TrainConfig, parse_voltages
from cartpos.rewards import reward_kind, transition_reward, user_function
from cartpos.rewards.user import code_identity

BUILTIN_DIR = "studies"
"""Folder of :mod:`cartpos.study` holding the shipped study files (package data)."""

TOP_KEYS: tuple[str, ...] = (
    "name", "title", "description", "seeds", "strata", "chunk_size", "base", "grid", "arm",
    "measure",
)
"""Keys allowed at the top of a study file."""

MEASURE_KEYS: tuple[str, ...] = ("eval_carts", "eval_grid", "exit_within", "band", "hold")
"""Keys allowed in ``[measure]``."""

ARM_EXTRA: tuple[str, ...] = ("name", "exit_within")
"""Keys an ``[[arm]]`` may hold besides config fields."""

EXPR_KEY = "reward_expr"
"""Study key for an expression reward; becomes ``TrainConfig(reward="expr:<expression>")``."""

DEFAULT_CHUNK_SIZE = 256
"""Runs per chunk: the unit of work written in one transaction (and lost at most on a kill)."""

FIELD_TYPES: dict[str, str] = {
    f.name: str(f.type) for f in fields(TrainConfig) if f.name != "seed"
}
"""Config fields a study may set, with their annotated types."""

MAX_CELLS = 10_000
"""Most cells (configs: arms x grid points) a study may have; counted before expanding."""

MAX_EVAL_CARTS = 10_000
"""Most eval carts (``eval_carts`` plus the ``eval_grid``) a study may have; counted before
the grid is expanded. Each costs every run a greedy rollout and a map entry in its row."""

NAME_RE = re.compile(FIELDS["name"].pattern)
"""A study's name (:data:`FIELDS` ``name``; whole names: ``NAME_RE.fullmatch``)."""
SEP = " · "
"""Separator of the parts of an arm label."""

_LABEL_BARE = ("reward", "integrator", "schedule", "state", "observation")


class StudyError(ConfigError):
    """A study file is malformed (one line: the file, the place and the bad value)."""


@dataclass(frozen=True)
class Cell:
    """One config of a study (all seeds): an arm within a stratum.

    Attributes
    ----------
    arm : str
        Label of the arm (comparison unit) it belongs to.
    stratum : str
        Label of its stratum (``""`` when the study has no strata).
    name : str
        The named arm it comes from (``""`` when the file has no ``[[arm]]``).
    values : tuple of (str, object)
        Its grid values, in the grid's order (strata keys included).
    config : TrainConfig
        The run config with ``seed = 0``.
    exit_within : int
        Steps within which sample 1's exits count (report option).
    """

    arm: str
    stratum: str
    name: str
    values: tuple[tuple[str, object], ...]
    config: TrainConfig
    exit_within: int

    @functools.cached_property
    def config_id(self) -> str:
        """Key of the cell's runs in a store (:func:`config_key` of its config, seed 0)."""
        return config_key(self.config)

    @functools.cached_property
    def reward_identity(self) -> dict | None:
        """The code identity of the cell's user reward (``None`` for built-ins, ``expr:``)."""
        return reward_identity(self.config.reward)

    def run_config(self, seed: int) -> TrainConfig:
        """The config of this cell's run with ``seed``."""
        return self.config.replace(seed=seed)

    def value(self, key: str, default=None):
        """The cell's grid value of ``key`` (``default`` if ``key`` is not a grid key)."""
        return dict(self.values).get(key, default)


@dataclass(frozen=True)
class Study:
    """A parsed, validated study.

    Attributes
    ----------
    name, title : str
    source : str
        Where it was read from (for messages and reports).
    seeds : range
        Seeds of every cell.
    cells : tuple of Cell
        Every config, arms in file order, grid in row-major order.
    arms : tuple of str
        Arm labels, in order.
    strata_keys : tuple of str
        Grid keys that define strata.
    eval_carts : tuple of (float, float)
        Carts ``(alpha, beta)`` on which every run's greedy policy is also rolled out.
    chunk_size : int
        Runs per chunk.
    band : float
        Half-width (m) of the task's band ``r ± band`` (``[measure] band``; default
        :data:`cartpos.analysis.criteria.DEFAULT_BAND`, the paper's 1 m).
    hold : int
        Last steps of the horizon a success spends in the band (``[measure] hold``; default
        :data:`cartpos.analysis.criteria.DEFAULT_HOLD`, or the shortest horizon of the cells if that
        is shorter).
    """

    name: str
    title: str
    source: str
    seeds: range
    cells: tuple[Cell, ...]
    arms: tuple[str, ...]
    strata_keys: tuple[str, ...]
    eval_carts: tuple[tuple[float, float], ...]
    chunk_size: int
    band: float = DEFAULT_BAND
    hold: int = DEFAULT_HOLD

    @property
    def n_runs(self) -> int:
        """Number of runs: cells times seeds."""
        return len(self.cells) * len(self.seeds)

    @property
    def integrators(self) -> tuple[str, ...]:
        """The integrators of its cells, each once, in the order the cells first use them."""
        return tuple(dict.fromkeys(c.config.integrator for c in self.cells))

    def arm_cells(self, arm: str) -> list[Cell]:
        """The cells (one per stratum) of ``arm``."""
        return [c for c in self.cells if c.arm == arm]

    def find(self, name: str, **values) -> Cell:
        """The cell of named arm ``name`` with the given grid values."""
        for c in self.cells:
            if c.name == name and all(c.value(k) == v for k, v in values.items()):
                return c
        raise StudyError(f"study {self.name!r} has no arm {name!r} with {values}")

    def default_store(self) -> Path:
        """The default store of the study: ``results/<name>.sqlite`` below the working dir."""
        return Path("results") / f"{self.name}.sqlite"


def reward_identity(reward: str) -> dict | None:
    """:func:`cartpos.rewards.user.code_identity` of a user reward (``None`` for the others)."""
    if reward_kind(reward) != "function":
        return None
    fn, _ = user_function(reward)
    return code_identity(fn, reward)


def config_key(config: TrainConfig) -> str:
    """The store key of a config's runs: its ``record_id()``, and for a user reward its code.

    Built-in and expression rewards are keyed by ``record_id()`` alone (so stores and the
    paper's claims stay as they were); a ``module:function`` reward's key also hashes its
    :func:`~cartpos.rewards.user.code_identity`, so an edited function (or another module of
    the same name found first) gives new runs under a new key, never rows mixed with the old.
    """
    rid = config.record_id()
    ident = reward_identity(config.reward)
    if ident is None:
        return rid
    return hashlib.sha256(f"{rid}+code:{ident['code_id']}".encode()).hexdigest()[:16]


# ---------------------------------------------------------------------- reading
def builtin_studies() -> dict[str, Path]:
    """The shipped study files, by name (``paper``, ``finer-voltages``, ``robustness``, ...)."""
    folder = resources.files("cartpos.study") / BUILTIN_DIR
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir()
            if str(p).endswith(".toml")}


def source_label(study: Study) -> str:
    """How a report names ``study``'s file: the built-in study's name, or the path as given.

    A built-in study is read from inside the installed package, an absolute path that says
    nothing to the reader (and differs between machines); its name is what the user typed
    and what ``cartpos study`` accepts. Any other file keeps the path the user gave.
    """
    for name, path in builtin_studies().items():
        if study.source == str(path):
            return name
    return study.source


def shipped_titles() -> dict[str, str]:
    """Every shipped study's name -> its title (the file's ``title``), in name order.

    The one list of shipped studies: ``cartpos study --help`` and the docs' lists are made
    from it, so a file added to the folder is listed everywhere.
    """
    out = {}
    for name, path in sorted(builtin_studies().items()):
        with open(path, "rb") as f:
            out[name] = str(tomllib.load(f).get("title", name))
    return out


def resolve_path(spec: str | Path) -> Path:
    """A study file path: ``spec`` if it exists, else the built-in study of that name."""
    path = Path(spec)
    if path.is_file():
        return path
    if path.is_dir():
        raise StudyError(f"study file {str(spec)!r} is a folder; give a study file (TOML) or "
                         "a built-in study name")
    if path.exists():
        raise StudyError(f"study file {str(spec)!r} is not a regular file")
    shipped = builtin_studies()
    if str(spec) in shipped:
        return shipped[str(spec)]
    if str(spec).removesuffix(".toml") in shipped and not path.parent.name:
        return shipped[str(spec).removesuffix(".toml")]
    raise StudyError(f"study file {str(spec)!r} not found (built-in studies: "
                     f"{', '.join(sorted(shipped))})")


def read_toml(path: Path) -> dict:
    """Read a study file's TOML, or raise :class:`StudyError` naming the syntax error."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"study file {str(path)!r}: not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise StudyError(f"study file {str(path)!r}: not UTF-8 text (byte "
                         f"{exc.object[exc.start]:#04x} at offset {exc.start}); a study file "
                         "is TOML") from None
    except OSError as exc:
        raise StudyError(f"study file {str(path)!r}: cannot read it ({exc.strerror})") from None


def load_study(spec: str | Path, seeds: range | None = None) -> Study:
    """Read, check and expand a study file (or built-in study name).

    Parameters
    ----------
    spec : str or path
        A TOML file, or the name of a built-in study.
    seeds : range, optional
        Overrides the file's seed range.
    """
    path = resolve_path(spec)
    data = read_toml(path)
    if seeds is not None:
        data["seeds"] = f"{seeds.start}:{seeds.stop}"
    return study_from_dict(data, str(path))


# ---------------------------------------------------------------------- checking
def parse_seed_range(text, where: str) -> range:
    """Parse ``"A:B"`` into ``range(A, B)`` (:func:`cartpos.core.validate.seed_range`)."""
    return seed_range(text, where, StudyError)


def _check_keys(table, allowed, where: str) -> dict:
    if not isinstance(table, dict):
        raise StudyError(f"{where} must be a table, got {table!r}")
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise StudyError(f"{where}: unknown key {unknown[0]!r} (allowed: "
                         f"{', '.join(allowed)})")
    return table


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _field_value(key: str, value, where: str):
    """Check one config value against the schema and return it as the config wants it.

    Every config field but the voltage set is a :data:`cartpos.core.validate.FIELDS` entry
    (its type, range or choices, and its message); a study file's TOML values have types, so
    a string is never read as a number (``strict``).
    """
    if key == EXPR_KEY:
        if not isinstance(value, str) or not value.strip():
            raise StudyError(f"{where}: {EXPR_KEY} must be a non-empty string, got {value!r}")
        return "reward", f"expr:{value}"
    if key not in FIELD_TYPES:
        raise StudyError(f"{where}: unknown key {key!r} (not a run-config field; allowed: "
                         f"{', '.join([*FIELD_TYPES, EXPR_KEY])})")
    if key == "voltages":
        return key, _voltage_set(value, where)
    return key, FIELDS[key].check(value, StudyError, where=where, strict=True)


def _voltage_set(value, where: str) -> tuple[float, ...]:
    """A voltage set: a list of numbers or a spec string (``"-5:5:1"``, ``"step:0.5"``)."""
    if isinstance(value, str):
        try:
            return parse_voltages(value)
        except CartposError as exc:
            raise StudyError(f"{where}: {exc}") from None
    if isinstance(value, list) and value and all(_is_number(v) for v in value):
        return tuple(float(v) for v in value)
    raise StudyError(f"{where}: voltages must be a list of numbers or a voltage spec string, "
                     f"got {value!r}")


def _fields(table: dict, where: str, skip: tuple[str, ...] = ()) -> dict:
    out: dict = {}
    for key, value in table.items():
        if key in skip:
            continue
        name, v = _field_value(key, value, where)
        if name in out:
            raise StudyError(f"{where}: give reward or {EXPR_KEY}, not both")
        out[name] = v
    return out


def _schema(key: str, value, where: str):
    """A study file's own value ``key`` checked by the schema (:data:`FIELDS`), at ``where``."""
    return FIELDS[key].check(value, StudyError, where=where, strict=True)


def _value_label(key: str, value) -> str:
    if key == "reward" and isinstance(value, str) and value.startswith("expr:"):
        return value[5:]
    if key in _LABEL_BARE:
        return str(value)
    if key == "voltages":
        return _value_label_voltages(value)
    if isinstance(value, float):
        return f"{key}={value:g}"
    return f"{key}={value}"


def _check_reward(spec: str, where: str, seen: dict[str, None]) -> None:
    if spec in seen:
        return
    try:
        transition_reward(spec)
    except CartposError as exc:
        raise StudyError(f"{where}: {exc}") from None
    seen[spec] = None


_EVAL_FIELDS = ("target", "x_min", "x_max", "dt", "x0", "v0")


def _check_eval_carts(config: TrainConfig, carts, where: str, seen: set[tuple]) -> None:
    """Check every eval cart is stable under ``config``'s integrator (once per distinct task)."""
    key = (config.integrator, *(getattr(config, k) for k in _EVAL_FIELDS))
    if key in seen or not carts:
        return
    task = {k: getattr(config, k) for k in _EVAL_FIELDS}
    for a, b in carts:
        try:
            check_stable(config.integrator, CartParams(**task, alpha=a, beta=b))
        except CartposError as exc:
            raise StudyError(f"{where}: eval cart ({a:g}, {b:g}): {exc}") from None
    seen.add(key)


def _eval_carts(value, where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list) or not all(
            isinstance(c, list) and len(c) == 2 and all(_is_number(x) for x in c)
            for c in value):
        raise StudyError(f"{where}: eval_carts must be a list of [alpha, beta] pairs, "
                         f"got {value!r}")
    return tuple((float(a), float(b)) for a, b in value)


def _eval_grid(value, where: str, before: int = 0) -> tuple[tuple[float, float], ...]:
    """The carts of ``[measure] eval_grid = {alphas = [...], betas = [...]}``, alpha-major.

    Refused before it is expanded when it, with the ``before`` eval carts listed, holds more
    than :data:`MAX_EVAL_CARTS`.
    """
    table = _check_keys(value, ("alphas", "betas"), f"{where} eval_grid")
    axes = []
    for key in ("alphas", "betas"):
        axis = table.get(key)
        if not isinstance(axis, list) or not axis:
            raise StudyError(f"{where}: eval_grid {key} must be a non-empty list of numbers, "
                             f"got {axis!r}")
        axes.append(axis)
    _check_eval_count(before + len(axes[0]) * len(axes[1]), where,
                      f"{len(axes[0]):,} alphas x {len(axes[1]):,} betas")
    for key, axis in zip(("alphas", "betas"), axes, strict=True):
        if not all(_is_number(v) for v in axis):
            raise StudyError(f"{where}: eval_grid {key} must be a non-empty list of numbers, "
                             f"got {axis!r}")
    return tuple(itertools.product(*([float(v) for v in a] for a in axes)))


def _check_eval_count(n: int, where: str, what: str) -> None:
    """Refuse more than :data:`MAX_EVAL_CARTS` eval carts, naming the count."""
    if n > MAX_EVAL_CARTS:
        raise StudyError(f"{where}: {n:,} eval carts ({what}) are more than the "
                         f"{MAX_EVAL_CARTS:,} a study may have: every run rolls its greedy "
                         f"policy on each ({n:,} rollouts a run) and stores a map entry of each")


def _value_label_voltages(value) -> str:
    """``"voltages=-5:5:0.5"`` for an evenly spaced set of more than 3 values, else the list."""
    step = (value[-1] - value[0]) / (len(value) - 1)
    if len(value) > 3 and step > 0 and all(
            math.isclose(b - a, step, rel_tol=1e-9) for a, b in itertools.pairwise(value)):
        return f"voltages={value[0]:g}:{value[-1]:g}:{step:.6g}"
    return "voltages=" + ",".join(f"{v:g}" for v in value)


@dataclass(frozen=True)
class _Measure:
    """A study file's ``[measure]`` table, checked (``hold`` ``None``: not given)."""

    carts: tuple[tuple[float, float], ...]
    exit_within: int | None
    band: float
    hold: int | None


@dataclass(frozen=True)
class _Arm:
    """A named arm of a study file: its name, its fields over ``[base]``, its exit_within."""

    name: str
    fields: dict
    exit_within: int | None


def study_from_dict(data: dict, source: str = "<study>") -> Study:
    """Check a study's parsed TOML and expand it into cells (see the module docstring)."""
    top = _check_keys(data, TOP_KEYS, f"study file {source!r}")
    pre = f"study file {source!r}"
    name = _schema("name", top.get("name"), pre)
    title = _schema("title", top.get("title", name), pre)
    if "description" in top:
        _schema("description", top["description"], pre)
    if "seeds" not in top:
        raise StudyError(f"{pre}: seeds is missing (give seeds = \"A:B\")")
    seeds = parse_seed_range(top["seeds"], f"{pre}: seeds")
    chunk = _schema("chunk_size", top.get("chunk_size", DEFAULT_CHUNK_SIZE), pre)
    base = _fields(_check_keys(top.get("base", {}), [*FIELD_TYPES, EXPR_KEY], f"{pre}, [base]"),
                   f"{pre}, [base]")
    grid = _grid(top.get("grid", {}), base, pre)
    strata = _strata_keys(top.get("strata", []), grid, pre)
    measure = _measure(top.get("measure", {}), f"{pre}, [measure]")
    named = _arms(top.get("arm", [{}]), base, grid, pre)
    _check_cell_count(named, grid, pre)
    cells = _expand(name, named, grid, strata, measure, pre)
    hold = measure.hold
    if hold is None:  # the default, or the shortest horizon if that is shorter
        hold = min([DEFAULT_HOLD, *(c.config.steps for c in cells)])
    return Study(name=name, title=title, source=source, seeds=seeds, cells=tuple(cells),
                 arms=tuple(dict.fromkeys(c.arm for c in cells)), strata_keys=tuple(strata),
                 eval_carts=measure.carts, chunk_size=chunk, band=measure.band,
                 hold=int(hold))


def _grid(table, base: dict, pre: str) -> dict[str, list]:
    """``[grid]``: config field -> its checked values (a key set in ``[base]`` is refused)."""
    if not isinstance(table, dict):
        raise StudyError(f"{pre}: [grid] must be a table, got {table!r}")
    grid: dict[str, list] = {}
    for key, values in table.items():
        where = f"{pre}, [grid] {key}"
        if not isinstance(values, list):
            raise StudyError(f"{where}: a grid entry must be a list of values, got {values!r}")
        if not values:
            raise StudyError(f"{where}: the grid entry is empty (give at least one value)")
        conv = [_field_value(key, v, where) for v in values]
        fname = conv[0][0]
        if fname in grid:
            raise StudyError(f"{where}: give reward or {EXPR_KEY} in the grid, not both")
        if fname in base:
            raise StudyError(f"{where}: {key} is set both in [base] and in [grid]")
        vals = [v for _, v in conv]
        if len(set(map(repr, vals))) != len(vals):
            raise StudyError(f"{where}: the grid entry repeats a value: {values!r}")
        grid[fname] = vals
    return grid


def _strata_keys(value, grid: dict, pre: str) -> list[str]:
    """``strata``: grid keys whose values are strata (``reward_expr`` read as ``reward``)."""
    if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
        raise StudyError(f"{pre}: strata must be a list of grid keys, got {value!r}")
    strata = ["reward" if s == EXPR_KEY else s for s in value]
    for s in strata:
        if s not in grid:
            raise StudyError(f"{pre}: strata names {s!r}, which is not a [grid] key")
    return strata


def _measure(table, where: str) -> _Measure:
    """``[measure]``: the eval carts (listed, then the grid's), exit_within, band and hold."""
    measure = _check_keys(table, MEASURE_KEYS, where)
    carts = _eval_carts(measure.get("eval_carts", []), where)
    _check_eval_count(len(carts), where, "eval_carts")
    if "eval_grid" in measure:
        carts += _eval_grid(measure["eval_grid"], where, len(carts))
    default_exit = measure.get("exit_within")
    if default_exit is not None:
        default_exit = _schema("exit_within", default_exit, where)
    hold = measure.get("hold")
    return _Measure(carts=carts, exit_within=default_exit,
                    band=_schema("band", measure.get("band", DEFAULT_BAND), where),
                    hold=None if hold is None else _schema("hold", hold, where))


def _arms(table, base: dict, grid: dict, pre: str) -> list[_Arm]:
    """``[[arm]]``: the named arms over ``[base]`` (one unnamed arm when the file has none)."""
    if not isinstance(table, list) or not table:
        raise StudyError(f"{pre}: [[arm]] must be one or more tables")
    named = [_arm(j, arm, len(table), base, grid, pre) for j, arm in enumerate(table)]
    names = [a.name for a in named]
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise StudyError(f"{pre}: two arms are named {twice!r}")
    return named


def _arm(j: int, arm, n_arms: int, base: dict, grid: dict, pre: str) -> _Arm:
    """The ``j``-th of ``n_arms`` arms, checked (a lone arm may go unnamed)."""
    where = f"{pre}, arm {j + 1}"
    _check_keys(arm, [*ARM_EXTRA, *FIELD_TYPES, EXPR_KEY], where)
    aname = arm.get("name", "" if n_arms == 1 and "name" not in arm else None)
    if not isinstance(aname, str) or (n_arms > 1 and not aname.strip()):
        raise StudyError(f"{where}: every arm needs a name (a non-empty string), "
                         f"got {arm.get('name')!r}")
    if aname:
        where = f"{pre}, arm {aname!r}"
    f = _fields(arm, where, skip=ARM_EXTRA)
    for key in f:
        if key in grid:
            raise StudyError(f"{where}: {key} is set both by the arm and in [grid]")
    ew = _schema("exit_within", arm["exit_within"], where) if "exit_within" in arm else None
    return _Arm(aname, {**base, **f}, ew)


def _check_cell_count(named: list[_Arm], grid: dict, pre: str) -> None:
    """Refuse more than :data:`MAX_CELLS` cells, counted before they are expanded."""
    n_cells = len(named) * math.prod(len(v) for v in grid.values())
    if n_cells > MAX_CELLS:
        sizes = " x ".join([f"{len(named)} arm(s)", *(f"{len(grid[k])} {k}" for k in grid)])
        raise StudyError(f"{pre}: the study has {n_cells:,} cells ({sizes}), more than the "
                         f"{MAX_CELLS:,} a study may have; split it into several studies")


def _expand(name: str, named: list[_Arm], grid: dict, strata: list[str], measure: _Measure,
            pre: str) -> list[Cell]:
    """Every arm crossed with every grid point, checked: the study's cells, in order."""
    keys = list(grid)
    arm_keys = [k for k in keys if k not in strata and len(grid[k]) > 1]
    cells: list[Cell] = []
    rewards_seen: dict[str, None] = {}
    carts_seen: set[tuple] = set()
    by_id: dict[str, str] = {}
    for arm in named:
        for combo in itertools.product(*(grid[k] for k in keys)):
            values = tuple(zip(keys, combo, strict=True))
            where = f"{pre}, arm {arm.name!r}" if arm.name else pre
            if values:
                where += " at " + ", ".join(f"{k}={v!r}" for k, v in values)
            config = _cell_config(arm, values, measure, where, rewards_seen, carts_seen)
            parts = [arm.name] if arm.name else []
            parts += [_value_label(k, v) for k, v in values if k in arm_keys]
            label = SEP.join(parts) or name
            stratum = SEP.join(_value_label(k, v) for k, v in values if k in strata)
            cell = Cell(label, stratum, arm.name, values, config,
                        arm.exit_within or measure.exit_within or config.steps)
            cid = cell.config_id
            if cid in by_id:
                raise StudyError(f"{pre}: arms {by_id[cid]!r} and {label!r} have the same "
                                 "config (each run is stored once per config and seed)")
            by_id[cid] = label
            cells.append(cell)
    return cells


def _cell_config(arm: _Arm, values: tuple, measure: _Measure, where: str,
                 rewards_seen: dict[str, None], carts_seen: set[tuple]) -> TrainConfig:
    """The config of ``arm`` at the grid point ``values`` (seed 0), with what it must satisfy.

    Its reward loads, every eval cart is stable under its integrator, and ``hold`` and
    ``exit_within`` fit in its horizon.
    """
    try:
        config = TrainConfig(**{**arm.fields, **dict(values), "seed": 0})
    except CartposError as exc:
        raise StudyError(f"{where}: {exc}") from None
    _check_reward(config.reward, where, rewards_seen)
    _check_eval_carts(config, measure.carts, where, carts_seen)
    if measure.hold is not None and measure.hold > config.steps:
        raise StudyError(f"{where}: [measure] hold {measure.hold} exceeds steps "
                         f"{config.steps}")
    exit_within = arm.exit_within or measure.exit_within or config.steps
    if exit_within > config.steps:
        raise StudyError(f"{where}: exit_within {exit_within} exceeds steps "
                         f"{config.steps}")
    return config


def config_study(name: str, config: TrainConfig, seeds: range, *,
                 eval_carts: Sequence[tuple[float, float]] = (),
                 chunk_size: int = DEFAULT_CHUNK_SIZE) -> Study:
    """A study of one config over ``seeds``: one cell, no grid (``cartpos train --seeds``).

    Parameters
    ----------
    name : str
        The study's name (recorded in its store).
    config : TrainConfig
        The runs' config (its seed is ignored).
    seeds : range
        Seeds to train.
    eval_carts : sequence of (float, float)
        Carts ``(alpha, beta)`` on which each greedy policy is also rolled out.
    chunk_size : int
        Runs per chunk.
    """
    if not NAME_RE.fullmatch(name):
        raise StudyError(f"study name {name!r} must be letters, digits, '-', '_' or '.'")
    config = config.replace(seed=0)
    cell = Cell(name, "", "", (), config, config.steps)
    return Study(name=name, title=name, source=f"<{name}>", seeds=seeds, cells=(cell,),
                 arms=(name,), strata_keys=(), eval_carts=tuple(eval_carts),
                 chunk_size=int(chunk_size), hold=min(DEFAULT_HOLD, config.steps))


def describe_config(config: TrainConfig) -> str:
    """The fields of ``config`` that differ from :class:`TrainConfig`'s defaults (seed aside)."""
    default = TrainConfig().to_dict()
    parts = []
    for k, v in config.to_dict().items():
        if k == "seed" or (k in default and v == default[k]):
            continue
        if isinstance(v, float) and math.isfinite(v):
            parts.append(f"{k}={v:g}")
        elif isinstance(v, list):
            parts.append(f"{k}=" + ",".join(f"{x:g}" for x in v))
        else:
            parts.append(f"{k}={v}")
    return ", ".join(parts) or "the paper's defaults"


def describe_integrators(names: Sequence[str]) -> str:
    """``"integrators paper-code, euler"``, or ``"integrator euler"`` for a single one."""
    return f"integrator{'s' if len(names) > 1 else ''} {', '.join(names)}"

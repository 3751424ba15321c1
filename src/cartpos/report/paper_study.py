"""The paper's whole study, run over many seeds and several integrators.

What runs (defaults in brackets)
--------------------------------
* The proportional controller ``V = Kp (r - x)`` at ``Kp`` in :data:`KPS` (0.2 and 0.1 V/m),
  unclipped, 50 steps at ``dt = 0.2`` s, from rest at 0, under each integrator.
* Tabular Q-learning with the paper's protocol for each of its three runs
  (:data:`cartpos.learn.train_config.PAPER_RUNS`: R1 quadratic at dt 0.2 s, R2 tent at dt 0.1 s, R3
  sparse at dt 0.2 s) under each integrator, for seeds ``0 .. N-1``: 100 samples x 30 rounds x
  at most 50 steps, learning rate 0.05, discount 0.9, Lin's schedule with ``n_train = 30000``,
  exact state keys, position observation, voltages -5..5 V.
* Every trained agent's greedy policy rolled out on the training cart (the "validation"
  rollout) and, for the paper's robustness test, on a cart with ``alpha = -1.01``
  (:data:`EVAL_ALPHA`).

The Q-learning runs are the study file ``studies/paper.toml`` (:func:`paper_study_spec`), run
through the same store and runner as ``cartpos study run`` (:mod:`cartpos.study`), so a rerun
resumes. :func:`run_paper_study` returns a :class:`PaperStudy` built from the store: per
integrator and run, one array per metric with one entry per seed (:attr:`Group.per_seed`).
Nothing here formats or compares against the paper; that is :mod:`cartpos.report.claims`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cartpos.analysis.criteria import DEFAULT_BAND, has_steady
from cartpos.analysis.metrics import STEADY_TOL, rollout_metrics
from cartpos.control.controllers import PController
from cartpos.core.dynamics import INTEGRATORS, CartParams
from cartpos.errors import ConfigError, check_choice
from cartpos.infra.heartbeat import Heartbeat
from cartpos.learn.engine.batch import BatchResult
from cartpos.learn.qlearning import Rollout
from cartpos.learn.single_run import ENGINES
from cartpos.learn.train_config import PAPER_RUNS, TrainConfig
from cartpos.learn.trajectory import rollout
from cartpos.report.defaults import (
    DEFAULT_SEEDS_ENGINE,
    STUDY_INTEGRATORS,
)
from cartpos.study.kept_rounds import KeptRounds, keep_rounds
from cartpos.study.measure import epsilon_zero_step
from cartpos.study.results import CellRuns, StudyResults
from cartpos.study.spec import Study as StudySpec
from cartpos.study.spec import read_toml, resolve_path, study_from_dict

SHOWN_SEED = 0
"""The seed whose single run the trajectory figures show."""

KPS: tuple[float, ...] = (0.2, 0.1)
"""Gains (V/m) of the paper's proportional controller figures."""

CONTROL_DT = 0.2
"""Step size (s) of the paper's proportional-controller simulations."""

EVAL_ALPHA = -1.01
"""The perturbed cart of the paper's section 6 (1/s)."""

KEEP_SAMPLES: dict[str, tuple[int, ...]] = {
    "R1": (1, 65, 100),
    "R2": (1, 25, 100),
    "R3": (1, 84, 100),
}
"""The samples whose 30 trajectories the paper plots, per run."""



def default_seeds() -> int:
    """Default seed count: :data:`DEFAULT_SEEDS_ENGINE` (the compiled engine is always there)."""
    return DEFAULT_SEEDS_ENGINE


def engine_name(engine: str = "auto") -> str:
    """What ``engine`` resolves to: ``"compiled"`` or ``"reference"`` (plain Python)."""
    return "compiled" if check_choice("engine", engine, ENGINES) == "auto" else engine


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, np.nan)
    out[: a.size] = a
    return out


@dataclass(frozen=True)
class Settings:
    """What to run.

    Parameters
    ----------
    seeds : int
        Number of seeds, ``>= 1``; seeds ``0 .. seeds-1`` are trained.
    integrators : tuple of str
        Integrators to study (each in :data:`cartpos.core.dynamics.INTEGRATORS`).
    samples, rounds, steps : int
        The protocol (100, 30, 50). Fewer samples are for tests only; the kept samples are
        then clipped to the last one.
    engine : {"auto", "compiled", "reference"}
        Training engine (:func:`cartpos.study.runner.train_configs`).
    """

    seeds: int
    integrators: tuple[str, ...] = STUDY_INTEGRATORS
    samples: int = 100
    rounds: int = 30
    steps: int = 50
    engine: str = "auto"

    def __post_init__(self) -> None:
        check_choice("engine", self.engine, ENGINES)
        for name in ("seeds", "samples", "rounds", "steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"--{name} must be an integer >= 1, got {value!r}")
        if not self.integrators:
            raise ConfigError("--integrator needs at least one integrator")
        for name in self.integrators:
            check_choice("integrator", name, INTEGRATORS)
        if len(set(self.integrators)) != len(self.integrators):
            raise ConfigError(f"--integrator repeats a name: {', '.join(self.integrators)}")

    def config(self, run: str, integrator: str, seed: int) -> TrainConfig:
        """The :class:`TrainConfig` of paper run ``run`` (R1/R2/R3) under ``integrator``."""
        return TrainConfig(integrator=integrator, seed=seed, samples=self.samples,
                           rounds=self.rounds, steps=self.steps, **PAPER_RUNS[run])

    def command(self) -> list[str]:
        """The ``cartpos reproduce`` arguments that rerun these settings, in the current syntax.

        ``--seeds``, ``--integrator`` (one comma list) and, when not the default, the hidden
        ``--samples`` and ``--engine``; the parser reads them back to these settings (a test
        does). ``rounds`` and ``steps`` are the protocol's (no option sets them).

        Examples
        --------
        >>> Settings(seeds=8, integrators=("euler", "exact")).command()
        ['cartpos', 'reproduce', '--seeds', '8', '--integrator', 'euler,exact']
        """
        argv = ["cartpos", "reproduce", "--seeds", str(self.seeds),
                "--integrator", ",".join(self.integrators)]
        if self.samples != Settings.samples:
            argv += ["--samples", str(self.samples)]
        if self.engine != Settings.engine:
            argv += ["--engine", self.engine]
        return argv

    def keep(self, run: str) -> tuple[int, ...]:
        """The paper's kept samples of ``run``, clipped to ``samples``, distinct and sorted."""
        return tuple(sorted({min(s, self.samples) for s in KEEP_SAMPLES[run]}))

    def to_dict(self) -> dict:
        """JSON-ready record of the settings."""
        return {"seeds": self.seeds, "seed_list": [0, self.seeds - 1],
                "integrators": list(self.integrators), "samples": self.samples,
                "rounds": self.rounds, "steps": self.steps}


@dataclass
class Group:
    """All seeds of one paper run under one integrator.

    Attributes
    ----------
    run : str
        ``R1``, ``R2`` or ``R3``.
    integrator : str
    config : TrainConfig
        The config of seed 0 (the others differ only in ``seed``).
    batch : BatchResult
        The stored runs, one row per seed (:func:`stored_batch`: no kept rounds).
    shown : KeptRounds
        The shown seed's (:data:`SHOWN_SEED`) rounds of every sample the paper plots, kept
        whole: a stored artifact of the study (:func:`cartpos.study.kept_rounds.keep_rounds`,
        the same run as the stored one: same config, same seed).
    per_seed : dict of str to numpy.ndarray
        One value per seed for every metric (see :func:`per_seed_metrics`).
    greedy_metrics : list of dict
        Each seed's stored metrics (:mod:`cartpos.study.measure`): the validation rollout's
        :func:`cartpos.analysis.metrics.rollout_metrics` and more.
    exit_within : int
        Steps within which sample 1's exits count (the study file's ``exit_within``).
    """

    run: str
    integrator: str
    config: TrainConfig
    batch: BatchResult
    shown: KeptRounds
    per_seed: dict[str, np.ndarray] = field(default_factory=dict)
    greedy_metrics: list[dict] = field(default_factory=list)
    exit_within: int = 50


@dataclass
class Control:
    """The proportional controller at one gain under one integrator."""

    kp: float
    integrator: str
    params: CartParams
    rollout: Rollout
    metrics: dict


@dataclass
class PaperStudy:
    """Everything the report needs: settings, controller runs and the trained groups."""

    settings: Settings
    engine: str
    control: dict[str, dict[float, Control]]
    groups: dict[str, dict[str, Group]]
    epsilon_zero_step: int
    elapsed_train_s: float = 0.0
    spec: StudySpec | None = None
    """The study file the runs come from."""
    cells: dict[str, CellRuns] | None = None
    trained_runs: int | None = None
    """Runs trained by this call (the others were in the store already); None: not known."""
    engine_s: float | None = None
    """Seconds spent loading the compiled engine, or compiling it on a first run."""

    def group(self, integrator: str, run: str) -> Group:
        """The :class:`Group` of ``run`` under ``integrator``."""
        return self.groups[integrator][run]


def run_control(kp: float, integrator: str, steps: int = 50) -> Control:
    """Roll the paper's unclipped P-controller at gain ``kp`` (V/m) for ``steps`` steps."""
    params = CartParams(dt=CONTROL_DT)
    ro = rollout(PController(kp, params.target), params, integrator, steps,
                 stop_out_of_bounds=False)
    return Control(kp, integrator, params, ro,
                   rollout_metrics(ro, params.target, band=DEFAULT_BAND))


def _num(value) -> float:
    return float("nan") if value is None else float(value)


def same_set(values, expected, tol: float = STEADY_TOL) -> bool:
    """Whether the set of ``values`` equals the set ``expected`` (each within ``tol``)."""
    if values is None:
        return False
    vals = np.unique(np.round(np.asarray(values, dtype=float), 9))
    exp = np.unique(np.asarray(expected, dtype=float))
    return vals.size == exp.size and bool(np.all(np.abs(vals - exp) <= tol + 1e-9))


PAPER_STUDY = "paper"
"""The built-in study file (``studies/paper.toml``) that ``cartpos reproduce`` runs."""


def paper_study_spec(settings: Settings) -> StudySpec:
    """The paper's study file with the settings' seeds, integrators and protocol.

    The file's arms (R1-R3 with their rewards, step sizes and ``exit_within``) and its
    ``eval_carts`` are used as they are; the settings replace the seed range, the integrator
    grid and the protocol sizes.
    """
    path = resolve_path(PAPER_STUDY)
    data = read_toml(path)
    data["seeds"] = f"0:{settings.seeds}"
    data.setdefault("grid", {})["integrator"] = list(settings.integrators)
    data.setdefault("base", {}).update(samples=settings.samples, rounds=settings.rounds,
                                       steps=settings.steps)
    return study_from_dict(data, str(path))


def stored_batch(runs: CellRuns, n_eval: int) -> BatchResult:
    """The stored runs of one cell as a :class:`BatchResult` (no kept samples, no Q-tables).

    Holds the learning curves, the greedy and eval rollouts (NaN padded, as the engine
    returns them), the step and state counts: what the figures and findings read.
    """
    cell = runs.cell
    cfg = cell.config
    n, steps = len(runs), cfg.steps
    a = runs.arrays
    term = runs.values("terminated") > 0
    ev_term = np.array([[bool(m[f"eval{j}_terminated"]) for j in range(n_eval)]
                        for m in runs.metrics], dtype=bool).reshape(n, n_eval)
    empty = np.zeros((n, 0, cfg.rounds, steps + 1))
    return BatchResult(
        configs=[cell.run_config(int(s)) for s in runs.seeds],
        learning_curves=runs.stacked("learning_curve").reshape(n, cfg.samples),
        round_totals=np.zeros((n, 0)),
        round_lengths=np.zeros((n, 0), np.int32),
        kept_samples=(),
        kept_positions=empty,
        kept_velocities=empty,
        kept_voltages=np.zeros((n, 0, cfg.rounds, steps)),
        greedy_positions=np.array([_pad(x, steps + 1) for x in a["greedy_positions"]]
                                  ).reshape(n, steps + 1),
        greedy_velocities=np.array([_pad(x, steps + 1) for x in a["greedy_velocities"]]
                                   ).reshape(n, steps + 1),
        greedy_voltages=np.array([_pad(x, steps) for x in a["greedy_voltages"]]
                                 ).reshape(n, steps),
        greedy_rewards=np.array([_pad(x, steps) for x in a["greedy_rewards"]]
                                ).reshape(n, steps),
        greedy_terminated=term,
        eval_positions=np.array(a["eval_positions"]).reshape(n, n_eval, steps + 1),
        eval_voltages=np.array(a["eval_voltages"]).reshape(n, n_eval, steps),
        eval_terminated=ev_term,
        total_steps=runs.values("total_steps").astype(np.int64),
        n_states=runs.values("n_states").astype(np.int64),
        q_tables=None,
        elapsed_s=0.0,
    )


def per_seed_metrics(runs: CellRuns) -> dict[str, np.ndarray]:
    """One array per metric, one entry per seed, from the stored runs of one cell.

    Keys (NaN where undefined): ``final_reward``, ``converged_after`` (never converged =
    ``samples``), ``converged`` (0/1), ``exit_fraction`` (fraction of sample 1's rounds that
    left the bounds within the cell's ``exit_within`` steps), the validation rollout's
    ``steady_start`` (never = ``steps``), ``steady_time_s``, ``has_steady``, ``steady_width``,
    ``mean_distance`` (mean ``|x - r|`` over one period of the steady cycle, m),
    ``distance_to_target``, ``target_in_range``, ``settle_step`` / ``settle_time_s`` (never =
    horizon), ``total_reward``, ``v1`` (velocity after the first step, m/s), ``a1``
    (m/s^2), ``peak_acceleration``, ``terminated``, ``total_steps``, ``n_states``,
    ``eps_zero_sample`` (the sample in which epsilon reached 0), and for the first eval cart
    (the perturbed cart) ``eval_max_dev`` (m; a trajectory that ended counts as the track
    length), ``eval_settles`` (0/1), ``eval_terminated``, ``eval_total_reward``.
    """
    cfg = runs.cell.config
    steps, dt, within = cfg.steps, cfg.dt, runs.cell.exit_within
    ps: dict[str, list] = {k: [] for k in (
        "final_reward", "converged_after", "converged", "exit_fraction", "steady_start",
        "steady_time_s", "has_steady", "steady_width", "mean_distance", "distance_to_target",
        "target_in_range", "settle_step", "settle_time_s", "total_reward", "v1", "a1",
        "peak_acceleration", "terminated", "total_steps", "n_states", "eps_zero_sample",
        "eval_max_dev", "eval_settles", "eval_terminated", "eval_total_reward")}
    lens_all, exits_all = runs.arrays["sample1_lengths"], runs.arrays["sample1_exits"]
    starts = [np.nan if m["steady_start"] is None else float(m["steady_start"])
              for m in runs.metrics]  # NaN: no steady state
    ps["has_steady"] = has_steady(starts).tolist()  # the registry's one definition
    for i, m in enumerate(runs.metrics):
        k = m["converged_after"]
        ps["final_reward"].append(float(m["final_reward"]))
        ps["converged_after"].append(float(cfg.samples if k is None else k))
        ps["converged"].append(float(k is not None))
        left = exits_all[i].astype(bool)
        ps["exit_fraction"].append(float(np.mean(left & (lens_all[i] <= within))))
        ss = m["steady_start"]
        ps["steady_start"].append(float(steps if ss is None else ss))
        ps["steady_time_s"].append(ps["steady_start"][-1] * dt)
        ps["steady_width"].append(_num(m["steady_width"]))
        ps["mean_distance"].append(_num(m["mean_distance"]))
        ps["distance_to_target"].append(_num(m["distance_to_target"]))
        ps["target_in_range"].append(_num(m["target_in_range"]))
        st = m["settle_step"]
        ps["settle_step"].append(float(steps if st is None else st))
        ps["settle_time_s"].append(ps["settle_step"][-1] * dt)
        ps["total_reward"].append(float(m["total_reward"]))
        ps["v1"].append(_num(m["v1"]))
        ps["a1"].append(_num(m["a1"]))
        ps["peak_acceleration"].append(_num(m["peak_acceleration"]))
        ps["terminated"].append(float(m["terminated"]))
        ps["total_steps"].append(float(m["total_steps"]))
        ps["n_states"].append(float(m["n_states"]))
        ps["eps_zero_sample"].append(_num(m["eps_zero_sample"]))
        ps["eval_max_dev"].append(_num(m.get("eval0_max_dev")))
        ps["eval_settles"].append(_num(m.get("eval0_settles")))
        ps["eval_terminated"].append(_num(m.get("eval0_terminated")))
        ps["eval_total_reward"].append(_num(m.get("eval0_total_reward")))
    return {k: np.asarray(v, dtype=float) for k, v in ps.items()}


ARRAYS_READ: tuple[str, ...] = (
    "learning_curve", "greedy_positions", "greedy_velocities", "greedy_voltages",
    "greedy_rewards", "eval_positions", "eval_voltages", "sample1_lengths", "sample1_exits")
"""Store columns the paper's report reads (all but none: the store holds nothing else)."""


def run_paper_study(settings: Settings, store: Path | str, progress: bool = False) -> PaperStudy:
    """Run the paper's study through its store and load it for the report.

    The Q-learning runs go through :func:`cartpos.study.runner.run_study` (only the runs the
    store lacks are trained: a rerun resumes); the shown seed's (:data:`SHOWN_SEED`) rounds
    of every sample the paper plots are the study's stored artifact
    (:func:`cartpos.study.kept_rounds.keep_rounds`: trained once, the same run as the stored
    one, then read back). The report reads the store and that artifact alone. Memory stays
    bounded: training holds one chunk at a time and the report about 3.5 KiB per run.

    Parameters
    ----------
    settings : Settings
        Seeds, integrators and protocol.
    store : path
        The study's SQLite store (created or resumed).
    progress : bool
        Show the engine stage and the progress bar on stderr.

    Returns
    -------
    PaperStudy
    """
    import time

    from cartpos.study.runner import run_study as run_cells

    spec = paper_study_spec(settings)
    t0 = time.perf_counter()
    results = run_cells(spec, store, progress=progress, engine=settings.engine)
    wanted = {spec.find(run, integrator=integ).config_id: settings.keep(run)
              for integ in settings.integrators for run in PAPER_RUNS}
    with Heartbeat("cartpos reproduce: the shown seed's rounds", enabled=progress):
        kept = keep_rounds(results, wanted, SHOWN_SEED, engine_name(settings.engine))
    with Heartbeat("cartpos reproduce: loading the stored runs", enabled=progress):
        study = _load_paper_study(settings, results, kept)
    study.elapsed_train_s = time.perf_counter() - t0
    study.trained_runs, study.engine_s = results.new, results.warm_up_s
    return study


def _load_paper_study(settings: Settings, results: StudyResults,
                      kept: dict[str, KeptRounds]) -> PaperStudy:
    """The :class:`PaperStudy` of a trained store: its runs, the controllers, the shown seeds.

    Reads only: the store through ``results``, the shown seed's rounds from ``kept``.
    """
    control: dict[str, dict[float, Control]] = {}
    for integ in settings.integrators:
        control[integ] = {kp: run_control(kp, integ, settings.steps) for kp in KPS}
    spec = results.study
    cells = results.cells(ARRAYS_READ)
    carts = np.asarray(spec.eval_carts, dtype=float).reshape(-1, 2)
    groups: dict[str, dict[str, Group]] = {}
    for integ in settings.integrators:
        groups[integ] = {}
        for run in PAPER_RUNS:
            cell = spec.find(run, integrator=integ)
            runs = cells[cell.config_id]
            assert runs.seeds.tolist() == list(range(settings.seeds)), "store lacks runs"
            groups[integ][run] = Group(
                run, integ, cell.config, stored_batch(runs, carts.shape[0]),
                kept[cell.config_id],
                per_seed_metrics(runs), runs.metrics, cell.exit_within)
    eps_zero = epsilon_zero_step(groups[settings.integrators[0]]["R1"].config)
    return PaperStudy(settings, engine_name(settings.engine), control, groups, eps_zero,
                      0.0, spec, cells)

"""The paper's whole study, run over many seeds and several integrators.

What runs (defaults in brackets)
--------------------------------
* The proportional controller ``V = Kp (r - x)`` at ``Kp`` in :data:`KPS` (0.2 and 0.1 V/m),
  unclipped, 50 steps at ``dt = 0.2`` s, from rest at 0, under each integrator.
* Tabular Q-learning with the paper's protocol for each of its three runs
  (:data:`cartpos.config.PAPER_RUNS`: R1 quadratic at dt 0.2 s, R2 tent at dt 0.1 s, R3
  sparse at dt 0.2 s) under each integrator, for seeds ``0 .. N-1``: 100 samples x 30 rounds x
  at most 50 steps, learning rate 0.05, discount 0.9, Lin's schedule with ``n_train = 30000``,
  exact state keys, position observation, voltages -5..5 V.
* Every trained agent's greedy policy rolled out on the training cart (the "validation"
  rollout) and, for the paper's robustness test, on a cart with ``alpha = -1.01``
  (:data:`EVAL_ALPHA`).

:func:`run_study` returns a :class:`Study` holding the raw results and, per integrator and run,
one array per metric with one entry per seed (:attr:`Group.per_seed`). Nothing here formats
or compares against the paper; that is :mod:`cartpos.report.claims`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from cartpos.agents.qlearning import Rollout
from cartpos.agents.schedules import epsilon_schedule
from cartpos.config import PAPER_RUNS, TrainConfig
from cartpos.control import PController
from cartpos.dynamics import INTEGRATORS, CartParams
from cartpos.errors import ConfigError, check_choice
from cartpos.metrics import STEADY_TOL, converged_after, rollout_metrics, trajectory_metrics
from cartpos.report.runs import (
    ENGINES,
    BatchResult,
    engine_available,
    engine_name,
    train_many,
)
from cartpos.rollout import rollout

STUDY_INTEGRATORS: tuple[str, ...] = ("paper-code", "euler", "exact")
"""Integrators of the default study: the published figures' physics, the text's, the truth."""

DEFAULT_SEEDS_ENGINE = 1000
"""Default number of seeds with the compiled engine (:mod:`cartpos.engine`): about 45 s."""

DEFAULT_SEEDS_REFERENCE = 20
"""Default number of seeds with the plain-Python reference loop (about 1.5 minutes, 2 cores)."""

SHOWN_SEED = 0
"""The seed whose single run the trajectory figures show."""

KPS: tuple[float, ...] = (0.2, 0.1)
"""Gains (V/m) of the paper's proportional controller figures."""

CONTROL_DT = 0.2
"""Step size (s) of the paper's proportional-controller simulations."""

EVAL_ALPHA = -1.01
"""The perturbed cart of the paper's section 6 (1/s)."""

BAND = 1.0
"""Half-width (m) of the paper's settling band ``r +- 1``."""

KEEP_SAMPLES: dict[str, tuple[int, ...]] = {
    "R1": (1, 65, 100),
    "R2": (1, 25, 100),
    "R3": (1, 84, 100),
}
"""The samples whose 30 trajectories the paper plots, per run."""

EXIT_WITHIN: dict[str, int] = {"R1": 10, "R2": 40, "R3": 10}
"""Steps within which the paper says most carts of sample 1 leave the bounds."""


def default_seeds() -> int:
    """Default seed count: :data:`DEFAULT_SEEDS_ENGINE` with the engine, else the reference's."""
    return DEFAULT_SEEDS_ENGINE if engine_available() else DEFAULT_SEEDS_REFERENCE


@dataclass(frozen=True)
class Settings:
    """What to run.

    Parameters
    ----------
    seeds : int
        Number of seeds, ``>= 1``; seeds ``0 .. seeds-1`` are trained.
    integrators : tuple of str
        Integrators to study (each in :data:`cartpos.dynamics.INTEGRATORS`).
    samples, rounds, steps : int
        The protocol (100, 30, 50). Fewer samples are for tests only; the kept samples are
        then clipped to the last one.
    engine : {"auto", "compiled", "reference"}
        Training engine (:func:`cartpos.report.runs.train_many`).
    """

    seeds: int
    integrators: tuple[str, ...] = STUDY_INTEGRATORS
    samples: int = 100
    rounds: int = 30
    steps: int = 50
    engine: str = "auto"

    def __post_init__(self) -> None:
        check_choice("engine", self.engine, ENGINES)
        if self.engine == "compiled" and not engine_available():
            raise ConfigError("--engine compiled: cartpos.engine is not importable")
        for name in ("seeds", "samples", "rounds", "steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"--{name} must be an integer >= 1, got {value!r}")
        if not self.integrators:
            raise ConfigError("--integrators needs at least one integrator")
        for name in self.integrators:
            check_choice("integrator", name, INTEGRATORS)
        if len(set(self.integrators)) != len(self.integrators):
            raise ConfigError(f"--integrators repeats a name: {', '.join(self.integrators)}")

    def config(self, run: str, integrator: str, seed: int) -> TrainConfig:
        """The :class:`TrainConfig` of paper run ``run`` (R1/R2/R3) under ``integrator``."""
        return TrainConfig(integrator=integrator, seed=seed, samples=self.samples,
                           rounds=self.rounds, steps=self.steps, **PAPER_RUNS[run])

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
        Raw results, one row per seed; only sample 1's rounds are kept (for claim 5).
    shown : BatchResult
        The shown seed (:data:`SHOWN_SEED`) trained again, alone, keeping the rounds of
        every sample the paper plots (identical run: same config, same seed).
    per_seed : dict of str to numpy.ndarray
        One value per seed for every metric (see :func:`group_metrics`).
    greedy_metrics : list of dict
        :func:`cartpos.metrics.rollout_metrics` of each seed's validation rollout.
    """

    run: str
    integrator: str
    config: TrainConfig
    batch: BatchResult
    shown: BatchResult
    per_seed: dict[str, np.ndarray] = field(default_factory=dict)
    greedy_metrics: list[dict] = field(default_factory=list)


@dataclass
class Control:
    """The proportional controller at one gain under one integrator."""

    kp: float
    integrator: str
    params: CartParams
    rollout: Rollout
    metrics: dict


@dataclass
class Study:
    """Everything the report needs: settings, controller runs and the trained groups."""

    settings: Settings
    engine: str
    control: dict[str, dict[float, Control]]
    groups: dict[str, dict[str, Group]]
    epsilon_zero_step: int
    elapsed_train_s: float = 0.0

    def group(self, integrator: str, run: str) -> Group:
        """The :class:`Group` of ``run`` under ``integrator``."""
        return self.groups[integrator][run]


def run_control(kp: float, integrator: str, steps: int = 50) -> Control:
    """Roll the paper's unclipped P-controller at gain ``kp`` (V/m) for ``steps`` steps."""
    params = CartParams(dt=CONTROL_DT)
    ro = rollout(PController(kp, params.target), params, integrator, steps,
                 stop_out_of_bounds=False)
    return Control(kp, integrator, params, ro, rollout_metrics(ro, params.target, band=BAND))


def _num(value) -> float:
    return float("nan") if value is None else float(value)


def _cycle_voltages(ro: Rollout, m: dict) -> list[float] | None:
    start, period = m["steady_start"], m["steady_period"]
    if start is None:
        return None
    v = ro.voltages[start:start + period]
    return [float(a) for a in v] if v.size == period else None


def same_set(values, expected, tol: float = STEADY_TOL) -> bool:
    """Whether the set of ``values`` equals the set ``expected`` (each within ``tol``)."""
    if values is None:
        return False
    vals = np.unique(np.round(np.asarray(values, dtype=float), 9))
    exp = np.unique(np.asarray(expected, dtype=float))
    return vals.size == exp.size and bool(np.all(np.abs(vals - exp) <= tol + 1e-9))


def group_metrics(group: Group, target: float) -> None:
    """Fill ``group.per_seed`` and ``group.greedy_metrics`` from ``group.batch``.

    Per-seed metrics (arrays of length ``seeds``; NaN where undefined):
    ``final_reward`` (average total reward of the last sample), ``converged_after``
    (:func:`cartpos.metrics.converged_after`, never converged = ``samples``),
    ``converged`` (0/1), ``exit_fraction`` (fraction of sample 1's rounds that left the bounds
    within :data:`EXIT_WITHIN` steps), the validation rollout's ``steady_start`` (never =
    ``steps``), ``steady_time_s``, ``has_steady``, ``steady_width``, ``mean_distance`` (mean
    ``|x - r|`` over one period of the steady cycle, m), ``distance_to_target``,
    ``target_in_range``, ``settle_step`` / ``settle_time_s`` (never = horizon), ``total_reward``,
    ``v1`` (velocity after the first step, m/s), ``a1`` (``v1 / dt``, m/s^2),
    ``peak_acceleration``, ``terminated``, ``total_steps``, ``n_states``, ``eps_zero_sample``
    (the sample in which epsilon reached 0, NaN if never), and for the perturbed cart
    ``eval_max_dev`` (largest ``|x_perturbed - x|`` over the common steps, m; a trajectory
    that ended counts as 30 m, the track length), ``eval_settles`` (0/1), ``eval_terminated``.
    """
    b, cfg = group.batch, group.config
    n = b.learning_curves.shape[0]
    steps, dt = cfg.steps, cfg.dt
    ps: dict[str, list] = {k: [] for k in (
        "final_reward", "converged_after", "converged", "exit_fraction", "steady_start",
        "steady_time_s", "has_steady", "steady_width", "mean_distance", "distance_to_target",
        "target_in_range", "settle_step", "settle_time_s", "total_reward", "v1", "a1",
        "peak_acceleration", "terminated", "total_steps", "n_states", "eps_zero_sample",
        "eval_max_dev", "eval_settles", "eval_terminated", "eval_total_reward")}
    group.greedy_metrics = []
    eps_zero = _epsilon_zero_step(cfg)
    within = EXIT_WITHIN[group.run]
    track = cfg.x_max - cfg.x_min
    for i in range(n):
        curve = b.learning_curves[i]
        k = converged_after(curve)
        ps["final_reward"].append(float(curve[-1]))
        ps["converged_after"].append(float(cfg.samples if k is None else k))
        ps["converged"].append(float(k is not None))
        lens = b.round_lengths[i, : cfg.rounds]
        first = b.kept_positions[i, 0]  # the only kept sample is sample 1
        left = np.array([_left_bounds(first[j], cfg) for j in range(cfg.rounds)])
        ps["exit_fraction"].append(float(np.mean(left & (lens <= within))))
        ro = b.greedy_rollout(i)
        m = rollout_metrics(ro, cfg.target, band=BAND)
        m["cycle_voltages"] = _cycle_voltages(ro, m)
        group.greedy_metrics.append(m)
        ps["steady_start"].append(float(steps if m["steady_start"] is None else m["steady_start"]))
        ps["steady_time_s"].append(ps["steady_start"][-1] * dt)
        ps["has_steady"].append(float(m["steady_start"] is not None))
        ps["steady_width"].append(_num(m["steady_width"]))
        cyc = m["steady_positions"]
        ps["mean_distance"].append(
            float("nan") if cyc is None else float(np.mean(np.abs(np.asarray(cyc) - target))))
        ps["distance_to_target"].append(_num(m["distance_to_target"]))
        ps["target_in_range"].append(_num(m["target_in_range"]))
        ps["settle_step"].append(float(steps if m["settle_step"] is None else m["settle_step"]))
        ps["settle_time_s"].append(ps["settle_step"][-1] * dt)
        ps["total_reward"].append(float(np.sum(ro.rewards)))
        v1 = float(ro.velocities[1]) if ro.velocities.size > 1 else float("nan")
        ps["v1"].append(v1)
        ps["a1"].append((v1 - float(ro.velocities[0])) / dt)
        ps["peak_acceleration"].append(_num(m["peak_acceleration"]))
        ps["terminated"].append(float(ro.terminated))
        ps["total_steps"].append(float(b.total_steps[i]))
        ps["n_states"].append(float(b.n_states[i]))
        cum = np.cumsum(b.round_lengths[i])
        hit = np.flatnonzero(cum >= eps_zero)
        ps["eps_zero_sample"].append(
            float(hit[0] // cfg.rounds + 1) if hit.size else float("nan"))
        ex = b.eval_positions[i, 0]
        ex = ex[~np.isnan(ex)]
        common = min(ex.size, ro.positions.size)
        dev = float(np.max(np.abs(ex[:common] - ro.positions[:common])))
        if ex.size != ro.positions.size:
            dev = max(dev, track)
        ps["eval_max_dev"].append(dev)
        term = bool(b.eval_terminated[i, 0])
        ps["eval_terminated"].append(float(term))
        s = None if term else trajectory_metrics(ex, cfg.target, dt, band=BAND)["settle_step"]
        ps["eval_settles"].append(float(s is not None))
        ps["eval_total_reward"].append(
            float(sum(r for r in b.eval_rewards[i, 0].tolist() if not math.isnan(r))))
    group.per_seed = {k: np.asarray(v, dtype=float) for k, v in ps.items()}


def _left_bounds(positions: np.ndarray, cfg: TrainConfig) -> bool:
    x = positions[~np.isnan(positions)]
    return bool(x.size and (x[-1] < cfg.x_min or x[-1] > cfg.x_max))


def _epsilon_zero_step(cfg: TrainConfig) -> int:
    """First global step at which epsilon is 0 under ``cfg``'s schedule (or ``max_steps``)."""
    n = max(cfg.max_steps, cfg.n_train + 1)
    return _zero_step(cfg.schedule, n, cfg.epsilon0, cfg.n_train, cfg.eps_min)


@functools.lru_cache(maxsize=16)
def _zero_step(schedule: str, n: int, eps0: float, n_train: int, eps_min: float) -> int:
    eps = epsilon_schedule(schedule, n, eps0=eps0, n_train=n_train, eps_min=eps_min)
    zero = np.flatnonzero(eps <= 0.0)
    return int(zero[0]) if zero.size else n


def study_tasks(settings: Settings) -> int:
    """Number of progress-bar units :func:`run_study` reports (runs plus controller rolls)."""
    return len(settings.integrators) * (len(PAPER_RUNS) * settings.seeds + len(KPS))


def run_study(settings: Settings, progress: Callable[[int], None] | None = None) -> Study:
    """Run the whole study.

    Parameters
    ----------
    settings : Settings
        Seeds, integrators and protocol.
    progress : callable, optional
        Called with a number of finished units (see :func:`study_tasks`).

    Returns
    -------
    Study
    """
    import time

    tick = progress or (lambda k: None)
    control: dict[str, dict[float, Control]] = {}
    for integ in settings.integrators:
        control[integ] = {}
        for kp in KPS:
            control[integ][kp] = run_control(kp, integ, settings.steps)
            tick(1)
    groups: dict[str, dict[str, Group]] = {}
    carts = np.array([[EVAL_ALPHA, CartParams().beta]])
    t0 = time.perf_counter()
    for integ in settings.integrators:
        groups[integ] = {}
        for run in PAPER_RUNS:
            configs = [settings.config(run, integ, s) for s in range(settings.seeds)]
            batch = train_many(configs, (1,), carts, progress=tick, engine=settings.engine)
            shown = train_many([configs[SHOWN_SEED]], settings.keep(run), carts,
                               engine=settings.engine)
            g = Group(run, integ, configs[0], batch, shown)
            group_metrics(g, configs[0].target)
            groups[integ][run] = g
    elapsed = time.perf_counter() - t0
    eps_zero = _epsilon_zero_step(settings.config("R1", settings.integrators[0], 0))
    return Study(settings, engine_name(settings.engine), control, groups,
                 eps_zero, elapsed)

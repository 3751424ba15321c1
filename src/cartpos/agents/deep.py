"""Deep agents on the Gymnasium environment: stable-baselines3 DQN, SAC and TD3.

This is the paper's "further areas of exploration": a neural network in place of the
Q-table, so that the agent can act on continuous states (``position`` or
``position-velocity`` observations under the ``euler`` or ``exact`` integrators, where the
tabular agent never sees the same state twice) and, with SAC or TD3, on a continuous voltage
(``Box(-1, 1)`` scaled to ``V = a * vmax``).

The task is exactly the tabular one: the same cart, reward, horizon and start, and the
greedy policy is scored by the same :func:`cartpos.metrics.rollout_metrics` on a
:func:`cartpos.rollout.rollout` of the deterministic policy.

Optional dependency
-------------------
torch and stable-baselines3 come from the ``deep`` extra (``pip install 'cartpos[deep]'``,
which pins the CPU build ``torch==2.13.0``). They are imported inside the functions that
need them, so ``import cartpos`` (and this module) works without them; a call that needs
them raises :class:`~cartpos.errors.CartposError` naming the extra.

Determinism
-----------
stable-baselines3 seeds Python's ``random``, NumPy's global generator and torch from
``seed=`` and the environment is reset with the same seed; torch runs on
``torch_threads`` (default 1) CPU threads. The same config therefore gives the same
result, bit for bit, on the same CPU and library versions. The global RNG states and torch's
thread count are restored when training ends, so a call leaves the caller's state untouched.

Cost (measured on this project's 2-core CPU, one thread)
--------------------------------------------------------
DQN runs about 350-650 environment steps per second (one gradient step per environment
step, batch 64, a 64-64 MLP), SAC about 130-190 and TD3 about 300-400, the lower ends with
the second core busy. DQN's default 20000 steps take 30-60 s, SAC's 10000 steps 55-80 s;
the easy paper-code task (DQN, 5000 steps) 9-10 s.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import gymnasium as gym
import numpy as np

from cartpos.agents.keying import OBSERVATIONS
from cartpos.agents.qlearning import Rollout
from cartpos.config import voltage_grid
from cartpos.dynamics import CART_FIELDS, INTEGRATORS, CartFields, check_stable
from cartpos.errors import CartposError, ConfigError, check_choice
from cartpos.metrics import rollout_metrics
from cartpos.rewards import canonical_reward
from cartpos.validate import Record, as_float, as_int, as_voltages

ALGOS: tuple[str, ...] = ("dqn", "sac", "td3")
"""Deep algorithms: DQN on the discrete voltage set, SAC and TD3 on the continuous voltage."""

INSTALL_HINT = "pip install 'cartpos[deep]'"


def require_deep():
    """Import and return ``(torch, stable_baselines3)``, or raise a :class:`CartposError`.

    Raises
    ------
    CartposError
        If torch or stable-baselines3 is not installed; the message names the extra.
    """
    try:
        import stable_baselines3
        import torch
    except ImportError as exc:
        raise CartposError(
            f"deep agents need torch and stable-baselines3 ({exc.name} is missing): "
            f"{INSTALL_HINT}"
        ) from None
    return torch, stable_baselines3


def deep_available() -> bool:
    """Whether the ``deep`` extra (torch, stable-baselines3) is importable."""
    try:
        require_deep()
    except CartposError:
        return False
    return True


@dataclass(frozen=True)
class DeepConfig(CartFields, Record):
    """Everything that determines one deep-RL run (frozen, validated, JSON-ready).

    Parameters
    ----------
    algo : str
        ``dqn`` (discrete voltages), ``sac`` or ``td3`` (continuous voltage in
        ``[-vmax, vmax]``).
    reward : str
        ``quadratic`` (R1), ``tent`` (R2), ``sparse`` (R3) or ``module:function``.
    integrator : str
        One of :data:`cartpos.dynamics.INTEGRATORS`.
    alpha, beta, target, x_min, x_max, dt, x0, v0 : float
        The cart (see :class:`cartpos.dynamics.CartParams`), SI units; the paper's defaults.
    horizon : int
        Steps per episode (the paper's 50).
    observation : str
        ``position`` (the paper's) or ``position-velocity``.
    voltages : tuple of float
        DQN's action set in V (the paper's integers -5..5); SAC/TD3 use only its largest
        magnitude ``vmax``.
    total_timesteps : int
        Training budget in environment steps (default 20000; the paper's tabular protocol
        takes at most 150000).
    seed : int
        Seed of SB3 (``random``, NumPy, torch, action space) and of the env's reset.
    gamma : float
        Discount (default 0.9, the paper's).
    learning_rate : float
        Adam step size (default 1e-3).
    buffer_size : int
        Replay buffer capacity in transitions (default 50000).
    learning_starts : int
        Steps of random actions before learning starts (default 500).
    batch_size : int
        Minibatch size (default 64).
    train_freq : int
        Environment steps between updates (default 1).
    gradient_steps : int
        Gradient steps per update (default 1).
    target_update_interval : int
        DQN: steps between target-network copies (default 250).
    exploration_fraction : float
        DQN: fraction of the budget over which epsilon falls from 1 (default 0.3).
    exploration_final_eps : float
        DQN: final epsilon (default 0.02).
    tau : float
        SAC/TD3: Polyak coefficient of the target networks (default 0.005).
    net_arch : tuple of int
        Hidden layer widths of every network (default ``(64, 64)``).
    scale_observations : bool
        Feed the networks ``(x - r) / L`` and ``v dt / L`` (``L = x_max - x_min``) instead of
        raw metres; on by default (networks train poorly on raw positions of order 10 m).
    torch_threads : int
        CPU threads for torch during training (default 1, for determinism and to leave the
        second core free).
    """

    algo: str = "dqn"
    reward: str = "sparse"
    integrator: str = "paper-code"
    horizon: int = 50
    observation: str = "position"
    voltages: tuple[float, ...] = voltage_grid()
    total_timesteps: int = 20_000
    seed: int = 0
    gamma: float = 0.9
    learning_rate: float = 1e-3
    buffer_size: int = 50_000
    learning_starts: int = 500
    batch_size: int = 64
    train_freq: int = 1
    gradient_steps: int = 1
    target_update_interval: int = 250
    exploration_fraction: float = 0.3
    exploration_final_eps: float = 0.02
    tau: float = 0.005
    net_arch: tuple[int, ...] = (64, 64)
    scale_observations: bool = True
    torch_threads: int = 1

    record_name: ClassVar[str] = "deep config"

    def __post_init__(self) -> None:
        check_choice("deep algorithm", self.algo, ALGOS)
        object.__setattr__(self, "reward", canonical_reward(self.reward))
        check_choice("integrator", self.integrator, INTEGRATORS)
        check_choice("observation", self.observation, OBSERVATIONS)
        for name in ("horizon", "total_timesteps", "seed", "buffer_size", "learning_starts",
                     "batch_size", "train_freq", "gradient_steps", "target_update_interval",
                     "torch_threads"):
            lowest = 0 if name in ("seed", "learning_starts") else 1
            object.__setattr__(self, name, as_int(name, getattr(self, name), lowest))
        for name, lo, hi in (("gamma", 0.0, 1.0), ("exploration_fraction", 0.0, 1.0),
                             ("exploration_final_eps", 0.0, 1.0), ("tau", 0.0, 1.0)):
            value = as_float(name, getattr(self, name))
            if not lo <= value <= hi:
                raise ConfigError(f"{name} must lie in [{lo}, {hi}], got {value!r}")
            object.__setattr__(self, name, value)
        lr = self.learning_rate
        if not (isinstance(lr, (int, float)) and math.isfinite(lr) and lr > 0):
            raise ConfigError(f"learning_rate must be a finite number > 0, got {lr!r}")
        object.__setattr__(self, "learning_rate", float(lr))
        object.__setattr__(self, "voltages", as_voltages(self.voltages))
        arch = tuple(int(w) for w in self.net_arch)
        if not arch or min(arch) < 1:
            raise ConfigError(f"net_arch must be positive layer widths, got {self.net_arch!r}")
        object.__setattr__(self, "net_arch", arch)
        object.__setattr__(self, "scale_observations", bool(self.scale_observations))
        check_stable(self.integrator, self.cart)  # also validates the cart

    @property
    def action_type(self) -> str:
        """``discrete`` for DQN, ``continuous`` for SAC and TD3."""
        return "discrete" if self.algo == "dqn" else "continuous"

    @property
    def vmax(self) -> float:
        """Largest voltage magnitude, in V (the continuous action's scale)."""
        return max(abs(v) for v in self.voltages)



# ---------------------------------------------------------------------------- environment
class ObservationScaler:
    """The affine map from the env's observation (m, m/s) to the networks' input.

    ``(x - r) / L`` and ``v dt / L`` with ``L = x_max - x_min``, from the *training* cart
    (so an agent evaluated on another cart sees the same map), or the identity.
    """

    def __init__(self, config: DeepConfig) -> None:
        n = 1 if config.observation == "position" else 2
        span = config.x_max - config.x_min
        if config.scale_observations:
            self.center = np.array([config.target, 0.0][:n])
            self.scale = np.array([span, span / config.dt][:n])
        else:
            self.center = np.zeros(n)
            self.scale = np.ones(n)
        self.n = n

    def __call__(self, obs) -> np.ndarray:
        """Scaled ``float32`` observation."""
        return ((np.asarray(obs, dtype=np.float64) - self.center) / self.scale).astype(
            np.float32)


class _ScaledObservation(gym.ObservationWrapper):
    """Apply an :class:`ObservationScaler` (observation space: unbounded float32 Box)."""

    def __init__(self, env: gym.Env, scaler: ObservationScaler) -> None:
        super().__init__(env)
        self.scaler = scaler
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (scaler.n,), np.float32)

    def observation(self, observation):
        return self.scaler(observation)


class _EpisodeRecorder(gym.Wrapper):
    """Record the return and length of every finished episode (the learning curve)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self._ret, self._len = 0.0, 0

    def reset(self, **kwargs):
        self._ret, self._len = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._ret += float(reward)
        self._len += 1
        if terminated or truncated:
            self.returns.append(self._ret)
            self.lengths.append(self._len)
        return obs, reward, terminated, truncated, info


def make_env(config: DeepConfig) -> gym.Env:
    """The training environment of ``config``: the cart env, scaled, recording episodes."""
    from cartpos.env import CartPositionEnv

    base = CartPositionEnv(
        reward=config.reward, integrator=config.integrator, alpha=config.alpha,
        beta=config.beta, target=config.target, x_min=config.x_min, x_max=config.x_max,
        dt=config.dt, x0=config.x0, v0=config.v0, horizon=config.horizon,
        voltages=config.voltages, observation=config.observation,
        action_type=config.action_type,
    )
    return _EpisodeRecorder(_ScaledObservation(base, ObservationScaler(config)))


# ---------------------------------------------------------------------------- policy
class DeepPolicy:
    """A trained SB3 model as a cartpos policy ``(x, v, k) -> V``.

    The model's deterministic action (``predict(..., deterministic=True)``) on the scaled
    observation of ``(x, v)``; DQN's index maps to ``voltages[i]``, SAC/TD3's ``a`` in
    ``[-1, 1]`` to ``a * vmax``. Stateless, so one instance serves any number of rollouts.
    """

    def __init__(self, model, config: DeepConfig) -> None:
        self.model = model
        self.config = config
        self.scaler = ObservationScaler(config)
        self.voltages = config.voltages
        self.vmax = config.vmax

    def __call__(self, x: float, v: float, k: int = 0) -> float:
        """Voltage (V) at position ``x`` (m) and velocity ``v`` (m/s); ``k`` is unused."""
        obs = self.scaler(np.array([x, v][: self.scaler.n]))
        action, _ = self.model.predict(obs, deterministic=True)
        if self.config.algo == "dqn":
            return self.voltages[int(np.asarray(action).reshape(-1)[0])]
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        return a * self.vmax


# ---------------------------------------------------------------------------- training
@dataclass
class DeepResult:
    """Everything one deep run produced.

    Attributes
    ----------
    config : DeepConfig
        The run.
    greedy : Rollout
        The deterministic policy from rest at ``x0`` for ``horizon`` steps, scored with the
        run's reward.
    metrics : dict
        :func:`cartpos.metrics.rollout_metrics` of ``greedy`` (band 1 m).
    learning_curve : numpy.ndarray
        Return of every training episode, in order.
    episode_lengths : numpy.ndarray
        Steps of every training episode (``int64``).
    elapsed_s : float
        Wall time of training and evaluation, in s.
    model : object
        The trained SB3 model (kept in memory only; never pickled by cartpos).
    """

    config: DeepConfig
    greedy: Rollout
    metrics: dict
    learning_curve: np.ndarray
    episode_lengths: np.ndarray
    elapsed_s: float
    model: object = field(repr=False, default=None)

    def policy(self) -> DeepPolicy:
        """The deterministic policy of the trained model."""
        return DeepPolicy(self.model, self.config)

    def record(self) -> dict:
        """A JSON-ready record with the keys of :func:`cartpos.experiment.run_record`."""
        g = self.greedy
        return {
            "agent": self.config.algo,
            "config": self.config.to_dict(),
            "learning_curve": self.learning_curve.tolist(),
            "episode_lengths": self.episode_lengths.tolist(),
            "total_steps": int(self.config.total_timesteps),
            "elapsed_s": float(self.elapsed_s),
            "greedy": {
                "positions": g.positions.tolist(),
                "velocities": g.velocities.tolist(),
                "voltages": g.voltages.tolist(),
                "rewards": g.rewards.tolist(),
                "metrics": self.metrics,
            },
        }


def _build_model(config: DeepConfig, env: gym.Env, sb3):
    common = dict(
        learning_rate=config.learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size,
        gamma=config.gamma, train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        policy_kwargs={"net_arch": list(config.net_arch)}, seed=config.seed, verbose=0,
        device="cpu",
    )
    if config.algo == "dqn":
        return sb3.DQN("MlpPolicy", env, target_update_interval=config.target_update_interval,
                       exploration_fraction=config.exploration_fraction,
                       exploration_final_eps=config.exploration_final_eps, **common)
    cls = sb3.SAC if config.algo == "sac" else sb3.TD3
    return cls("MlpPolicy", env, tau=config.tau, **common)


def train_deep(config: DeepConfig) -> DeepResult:
    """Train ``config.algo`` on the cart for ``config.total_timesteps`` steps.

    Parameters
    ----------
    config : DeepConfig
        The run.

    Returns
    -------
    DeepResult
        Greedy rollout and its metrics, episode returns, wall time, the model.

    Raises
    ------
    CartposError
        If the ``deep`` extra is not installed.
    """
    torch, sb3 = require_deep()
    from cartpos.rollout import rollout

    t0 = time.perf_counter()
    # SB3 seeds the global generators; restore them so the caller's state is untouched.
    py_state, np_state = random.getstate(), np.random.get_state()  # noqa: NPY002
    torch_state, threads = torch.get_rng_state(), torch.get_num_threads()
    try:
        torch.set_num_threads(config.torch_threads)
        env = make_env(config)
        env.reset(seed=config.seed)
        model = _build_model(config, env, sb3)
        model.learn(total_timesteps=config.total_timesteps)
        policy = DeepPolicy(model, config)
        greedy = rollout(policy, config.cart, config.integrator, config.horizon,
                         reward=config.reward)
    finally:
        random.setstate(py_state)
        np.random.set_state(np_state)  # noqa: NPY002
        torch.set_rng_state(torch_state)
        torch.set_num_threads(threads)
    recorder = env
    return DeepResult(
        config=config,
        greedy=greedy,
        metrics=rollout_metrics(greedy, config.target, band=1.0),
        learning_curve=np.asarray(recorder.returns, dtype=np.float64),
        episode_lengths=np.asarray(recorder.lengths, dtype=np.int64),
        elapsed_s=time.perf_counter() - t0,
        model=model,
    )


def train_dqn(config: DeepConfig) -> DeepResult:
    """Train DQN on the discrete voltage set (``config.algo`` is set to ``dqn``)."""
    return train_deep(config if config.algo == "dqn" else config.replace(algo="dqn"))


def train_sac(config: DeepConfig) -> DeepResult:
    """Train a continuous-voltage agent: TD3 if ``config.algo == "td3"``, else SAC."""
    return train_deep(config if config.algo in ("sac", "td3") else config.replace(algo="sac"))


def random_baseline(config: DeepConfig, episodes: int = 20, seed: int = 0) -> np.ndarray:
    """Returns of ``episodes`` uniformly random-action episodes on the config's task.

    The reference a trained agent must beat. Random actions come from a
    :class:`numpy.random.Generator` seeded with ``SeedSequence(seed)``.
    """
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    env = make_env(config)
    env.reset(seed=int(seed))
    for _ in range(int(episodes)):
        env.reset()
        done = False
        while not done:
            if config.algo == "dqn":
                action = int(rng.integers(0, len(config.voltages)))
            else:
                action = rng.uniform(-1.0, 1.0, size=1).astype(np.float32)
            _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    return np.asarray(env.returns, dtype=np.float64)


# ---------------------------------------------------------------------------- study
DEFAULT_BUDGETS: dict[str, int] = {"dqn": 20_000, "sac": 10_000, "td3": 10_000}
"""Default training budgets of :func:`deep_study`, in environment steps."""


def _study_row(config: DeepConfig) -> dict:
    res = train_deep(config)
    m = res.metrics
    x_end = float(res.greedy.positions[-1])
    return {
        "algo": config.algo, "integrator": config.integrator,
        "observation": config.observation, "reward": config.reward, "seed": config.seed,
        "timesteps": config.total_timesteps, "elapsed_s": res.elapsed_s,
        "total_reward": m["total_reward"], "settle_step": m["settle_step"],
        "steady_start": m["steady_start"], "steady_width": m["steady_width"],
        "distance_to_target": m["distance_to_target"], "terminated": m["terminated"],
        "final_distance": abs(x_end - config.target),
        "tail_width": float(np.ptp(res.greedy.positions[-10:])),
        "final_return": float(np.mean(res.learning_curve[-10:]))
        if res.learning_curve.size else None,
    }


def deep_study(
    seeds: int = 3,
    *,
    algos: tuple[str, ...] = ("dqn", "sac"),
    integrators: tuple[str, ...] = ("euler", "exact"),
    observations: tuple[str, ...] = ("position", "position-velocity"),
    budgets: dict[str, int] | None = None,
    base: DeepConfig | None = None,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict]:
    """Train every (algo, integrator, observation, seed) and return one row per run.

    Parameters
    ----------
    seeds : int
        Seeds ``0 .. seeds - 1`` per cell.
    algos, integrators, observations : tuple of str
        The grid of runs.
    budgets : dict, optional
        Steps per algorithm (default :data:`DEFAULT_BUDGETS`).
    base : DeepConfig, optional
        Everything else (default: the paper's cart, sparse reward, horizon 50).
    workers : int
        Processes to spread the runs over (each uses ``base.torch_threads`` threads).
    progress : callable, optional
        Called with ``(done, total)`` after each run.

    Returns
    -------
    list of dict
        Keys ``algo, integrator, observation, reward, seed, timesteps, elapsed_s,
        total_reward, settle_step, steady_start, steady_width, distance_to_target,
        terminated, final_distance`` (m), ``tail_width`` (m, range of the last 10
        positions), ``final_return`` (mean of the last 10 training episodes).
    """
    require_deep()
    base = DeepConfig() if base is None else base
    budgets = {**DEFAULT_BUDGETS, **(budgets or {})}
    configs = [base.replace(algo=a, integrator=i, observation=o, seed=s,
                            total_timesteps=budgets[a])
               for a in algos for i in integrators for o in observations
               for s in range(int(seeds))]
    rows: list[dict] = []
    if int(workers) <= 1:
        for n, c in enumerate(configs, 1):
            rows.append(_study_row(c))
            if progress is not None:
                progress(n, len(configs))
        return rows
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(int(workers), mp_context=mp.get_context("spawn")) as pool:
        for n, row in enumerate(pool.map(_study_row, configs), 1):
            rows.append(row)
            if progress is not None:
                progress(n, len(configs))
    return rows


# ---------------------------------------------------------------------------- CLI
def deep_config_from_args(args, seed: int = 0) -> DeepConfig:
    """The :class:`DeepConfig` named by ``cartpos train`` arguments (``--agent`` != tabular).

    Uses ``--reward``, ``--integrator``, the cart arguments, ``--observation``,
    ``--voltages``, ``--steps`` (the horizon), ``--gamma`` and ``--timesteps``, with
    ``seed``; the tabular-only arguments (``--lr``, ``--schedule``, ``--state``,
    ``--engine``, ...) are ignored.
    """
    from cartpos.config import parse_voltages

    agent = args.agent
    timesteps = getattr(args, "timesteps", None)
    return DeepConfig(
        algo=agent, reward=args.reward, integrator=args.integrator,
        horizon=args.steps, observation=args.observation,
        voltages=parse_voltages(args.voltages), gamma=args.gamma, seed=seed,
        total_timesteps=DEFAULT_BUDGETS[agent] if timesteps is None else timesteps,
        **{f: getattr(args, f) for f in CART_FIELDS},
    )


def run_cli(args) -> int:
    """``cartpos train --agent dqn|sac|td3``: train, then print/save the run record."""
    import sys

    from cartpos.cli.common import print_json
    from cartpos.io import check_writable_dir, output_dir, write_json

    check_choice("agent", args.agent, ("tabular", *ALGOS))
    if getattr(args, "seeds", None) is not None:
        raise ConfigError(f"--seeds is for the tabular agent; run --agent {args.agent} "
                          "once per --seed")
    seed = 0 if args.seed is None else args.seed
    if seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {seed}")
    config = deep_config_from_args(args, seed)
    if args.out is not None:
        check_writable_dir(args.out)
    if not args.out and not args.json:
        raise ConfigError("nothing to do: give --out DIR and/or --json")
    result = train_deep(config)
    record = result.record()
    if args.out:
        with output_dir(args.out) as stage:
            write_json(stage / "run.json", record)
    if args.json:
        print_json(record)
    else:
        m = record["greedy"]["metrics"]
        sys.stderr.write(
            f"trained {config.algo} on {config.reward} / {config.integrator} / "
            f"{config.observation} seed {config.seed}: {config.total_timesteps} steps in "
            f"{result.elapsed_s:.1f} s, greedy total {m['total_reward']:.6g}, settle_step "
            f"{m['settle_step']}; wrote {args.out}\n"
        )
    return 0


def summarize_study(rows: list[dict], n_boot: int = 2000, seed: int = 0) -> list[dict]:
    """Aggregate :func:`deep_study` rows over seeds: one row per (algo, integrator, observation).

    Keys: ``algo, integrator, observation, timesteps, seeds``, ``settled_share`` (fraction of
    seeds whose greedy rollout ends within +-1 m of r), ``total_reward_median`` with its 95 %
    bootstrap interval ``total_reward_ci_low/high``, ``final_distance_median`` (m) and
    ``elapsed_s_median`` (s).
    """
    from cartpos.stats import summarize

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["algo"], r["integrator"], r["observation"]), []).append(r)
    out = []
    for (algo, integ, obs), rs in groups.items():
        tot = summarize([r["total_reward"] for r in rs], n_boot=n_boot, seed=seed)
        out.append({
            "algo": algo, "integrator": integ, "observation": obs,
            "timesteps": rs[0]["timesteps"], "seeds": len(rs),
            "settled_share": float(np.mean([r["settle_step"] is not None for r in rs])),
            "total_reward_median": tot["median"], "total_reward_ci_low": tot["ci_low"],
            "total_reward_ci_high": tot["ci_high"],
            "final_distance_median": float(np.median([r["final_distance"] for r in rs])),
            "elapsed_s_median": float(np.median([r["elapsed_s"] for r in rs])),
        })
    return out


def study_markdown(summary: list[dict]) -> str:
    """:func:`summarize_study` output as a GitHub markdown table."""
    lines = ["| agent | integrator | observation | budget (steps) | seeds | settles within "
             "±1 m | total reward, median [95 % CI] | final distance to r (m) | "
             "train time (s) |", "|" + "---|" * 9]
    for r in summary:
        lines.append(
            f"| {r['algo'].upper()} | {r['integrator']} | {r['observation']} | "
            f"{r['timesteps']} | {r['seeds']} | {100 * r['settled_share']:.0f}% | "
            f"{r['total_reward_median']:.4g} [{r['total_reward_ci_low']:.4g}, "
            f"{r['total_reward_ci_high']:.4g}] | {r['final_distance_median']:.2g} | "
            f"{r['elapsed_s_median']:.0f} |")
    return "\n".join(lines)

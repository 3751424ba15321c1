"""What determines one deep-RL run: :class:`DeepConfig`, the algorithms and their defaults."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from cartpos.core.dynamics import (
    CART_FIELDS,
    DEFAULT_INTEGRATOR,
    CartFields,
    check_stable,
)
from cartpos.core.validate import FIELDS, Record, as_voltages, check_fields
from cartpos.errors import ConfigError, UnknownNameError
from cartpos.learn.train_config import voltage_grid
from cartpos.rewards import canonical_reward

ALGOS: tuple[str, ...] = FIELDS["algo"].choices
"""Deep algorithms (the schema's words): DQN and PPO on the discrete voltage set, SAC and TD3
on the continuous voltage."""

ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "dqn": {"total_timesteps": 20_000},
    "ppo": {"total_timesteps": 50_000, "n_envs": 8, "learning_rate": 3e-4},
    "sac": {"total_timesteps": 10_000},
    "td3": {"total_timesteps": 10_000},
}
"""Per-algorithm defaults that :meth:`DeepConfig.for_algo` (the CLI, the studies) applies."""

DEFAULT_BUDGETS: dict[str, int] = {a: d["total_timesteps"] for a, d in ALGO_DEFAULTS.items()}
"""Default training budget of each algorithm, in environment steps."""


@dataclass(frozen=True)
class DeepConfig(CartFields, Record):
    """Everything that determines one deep-RL run (frozen, validated, JSON-ready).

    Parameters
    ----------
    algo : str
        ``dqn`` or ``ppo`` (discrete voltages), ``sac`` or ``td3`` (continuous voltage in
        ``[-vmax, vmax]``).
    reward : str
        ``quadratic`` (R1), ``tent`` (R2), ``sparse`` (R3) or ``module:function``.
    integrator : str
        One of :data:`cartpos.core.dynamics.INTEGRATORS` (default
        :data:`~cartpos.core.dynamics.DEFAULT_INTEGRATOR`, ``euler``).
    alpha, beta, target, x_min, x_max, dt, x0, v0 : float
        The cart (see :class:`cartpos.core.dynamics.CartParams`), SI units; the paper's defaults.
    horizon : int
        Steps per episode (the paper's 50).
    observation : str
        ``position`` (the paper's) or ``position-velocity``.
    voltages : tuple of float
        The discrete action set in V (the paper's integers -5..5); SAC/TD3 use only its
        largest magnitude ``vmax``.
    total_timesteps : int
        Training budget in environment steps, summed over the ``n_envs`` environments
        (default 20000; the paper's tabular protocol takes at most 150000).
    seed : int
        Seed of SB3 (``random``, NumPy, torch, action space) and of the env's reset.
    n_envs : int
        Environments stepped together, as one native vector env
        (:class:`cartpos.envs.vector_env.CartPositionVectorEnv`) behind SB3's ``VecEnv`` API
        (default 1; PPO's default through :meth:`for_algo` is 8).
    gamma : float
        Discount (default 0.9, the paper's).
    learning_rate : float
        Adam step size (default 1e-3; PPO's default through :meth:`for_algo` is 3e-4).
    buffer_size : int
        Replay buffer capacity in transitions (default 50000; DQN, SAC, TD3).
    learning_starts : int
        Steps of random actions before learning starts (default 500; DQN, SAC, TD3).
    batch_size : int
        Minibatch size (default 64).
    train_freq : int
        Environment steps between updates (default 1; DQN, SAC, TD3).
    gradient_steps : int
        Gradient steps per update (default 1; DQN, SAC, TD3).
    target_update_interval : int
        DQN: steps between target-network copies (default 250).
    exploration_fraction : float
        DQN: fraction of the budget over which epsilon falls from 1 (default 0.3).
    exploration_final_eps : float
        DQN: final epsilon (default 0.02).
    tau : float
        SAC/TD3: Polyak coefficient of the target networks (default 0.005).
    n_steps : int
        PPO: steps per environment between updates (default 256).
    n_epochs : int
        PPO: passes over each rollout (default 10).
    gae_lambda : float
        PPO: GAE parameter in [0, 1] (default 0.95).
    clip_range : float
        PPO: clipping parameter in (0, 1] (default 0.2).
    ent_coef : float
        PPO: entropy bonus coefficient, >= 0 (default 0).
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
    integrator: str = DEFAULT_INTEGRATOR
    horizon: int = 50
    observation: str = "position"
    voltages: tuple[float, ...] = voltage_grid()
    total_timesteps: int = 20_000
    seed: int = 0
    n_envs: int = 1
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
    n_steps: int = 256
    n_epochs: int = 10
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    net_arch: tuple[int, ...] = (64, 64)
    scale_observations: bool = True
    torch_threads: int = 1

    record_name: ClassVar[str] = "deep config"

    schema_fields: ClassVar[tuple[str, ...]] = (
        "algo", "integrator", "observation", "horizon", "total_timesteps", "seed", "n_envs",
        "buffer_size", "learning_starts", "batch_size", "train_freq", "gradient_steps",
        "target_update_interval", "n_steps", "n_epochs", "torch_threads", "gamma",
        "learning_rate", "exploration_fraction", "exploration_final_eps", "tau", "gae_lambda",
        "clip_range", "ent_coef")
    """The deep config's words and numbers, checked by the one schema
    (:data:`cartpos.core.validate.FIELDS`; an unknown word raises
    :class:`~cartpos.errors.UnknownNameError`)."""

    def __post_init__(self) -> None:
        check_fields(self, self.schema_fields[:1])  # the algorithm first: it names the agent
        object.__setattr__(self, "reward", canonical_reward(self.reward))
        check_fields(self, self.schema_fields[1:])
        if self.algo == "ppo" and self.n_steps * self.n_envs < 2:
            raise ConfigError(f"PPO needs n_steps * n_envs >= 2, got {self.n_steps} * "
                              f"{self.n_envs}")
        object.__setattr__(self, "voltages", as_voltages(self.voltages))
        arch = tuple(int(w) for w in self.net_arch)
        if not arch or min(arch) < 1:
            raise ConfigError(f"net_arch must be positive layer widths, got {self.net_arch!r}")
        object.__setattr__(self, "net_arch", arch)
        object.__setattr__(self, "scale_observations", bool(self.scale_observations))
        check_stable(self.integrator, self._check_cart())  # the cart fields, stored as floats

    @classmethod
    def for_algo(cls, algo: str, **fields: Any) -> DeepConfig:
        """A config of ``algo`` with its :data:`ALGO_DEFAULTS`, then ``fields`` on top."""
        FIELDS["algo"].check(algo, UnknownNameError)
        return cls(algo=algo, **{**ALGO_DEFAULTS[algo], **fields})

    @property
    def action_type(self) -> str:
        """``discrete`` for DQN and PPO, ``continuous`` for SAC and TD3."""
        return "discrete" if self.algo in ("dqn", "ppo") else "continuous"

    @property
    def vmax(self) -> float:
        """Largest voltage magnitude, in V (the continuous action's scale)."""
        return max(abs(v) for v in self.voltages)

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the cart environment (single or vector) of this run."""
        return {"reward": self.reward, "integrator": self.integrator,
                **{f: getattr(self, f) for f in CART_FIELDS},
                "horizon": self.horizon, "voltages": self.voltages,
                "observation": self.observation, "action_type": self.action_type}

"""Training and evaluating one deep agent: :func:`train_deep` and the policy it returns.

Determinism
-----------
stable-baselines3 seeds Python's ``random``, NumPy's global generator and torch from
``seed=`` and resets the environments with it; torch runs on ``torch_threads`` (default 1)
CPU threads. The same config therefore gives the same result, bit for bit, on the same CPU
and library versions. The global RNG states and torch's thread count are restored when
training ends, so a call leaves the caller's state untouched.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass, field

import numpy as np

from cartpos.analysis.metrics import rollout_metrics
from cartpos.deep.config import DeepConfig
from cartpos.deep.extra import require_deep
from cartpos.deep.make_envs import ObservationScaler, make_env, make_vec_env
from cartpos.learn.qlearning import Rollout


class DeepPolicy:
    """A trained SB3 model as a cartpos policy ``(x, v, k) -> V``.

    The model's deterministic action (``predict(..., deterministic=True)``) on the scaled
    observation of ``(x, v)``; a discrete action ``i`` (DQN, PPO) maps to ``voltages[i]``,
    SAC/TD3's ``a`` in ``[-1, 1]`` to ``a * vmax``. Stateless, so one instance serves any
    number of rollouts.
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
        if self.config.action_type == "discrete":
            return self.voltages[int(np.asarray(action).reshape(-1)[0])]
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        return a * self.vmax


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
        :func:`cartpos.analysis.metrics.rollout_metrics` of ``greedy`` (band 1 m).
    learning_curve : numpy.ndarray
        Return of every training episode, in the order they finished.
    episode_lengths : numpy.ndarray
        Steps of every training episode (``int64``).
    elapsed_s : float
        Wall time of training and evaluation, in s.
    trained_steps : int
        Environment steps actually trained on, summed over the environments (PPO rounds
        the budget up to whole rollouts of ``n_steps * n_envs``).
    model : object
        The trained SB3 model (kept in memory only; never pickled by cartpos).
    """

    config: DeepConfig
    greedy: Rollout
    metrics: dict
    learning_curve: np.ndarray
    episode_lengths: np.ndarray
    elapsed_s: float
    trained_steps: int = 0
    model: object = field(repr=False, default=None)

    def policy(self) -> DeepPolicy:
        """The deterministic policy of the trained model."""
        return DeepPolicy(self.model, self.config)

    def record(self) -> dict:
        """A JSON-ready record with the keys of :func:`cartpos.learn.single_run.run_record`."""
        g = self.greedy
        return {
            "agent": self.config.algo,
            "config": self.config.to_dict(),
            "learning_curve": self.learning_curve.tolist(),
            "episode_lengths": self.episode_lengths.tolist(),
            "total_steps": int(self.config.total_timesteps),
            "trained_steps": int(self.trained_steps),
            "elapsed_s": float(self.elapsed_s),
            "greedy": {
                "positions": g.positions.tolist(),
                "velocities": g.velocities.tolist(),
                "voltages": g.voltages.tolist(),
                "rewards": g.rewards.tolist(),
                "metrics": self.metrics,
            },
        }


def build_model(config: DeepConfig, env, sb3):
    """The untrained SB3 model of ``config`` on ``env`` (a ``gym.Env`` or an SB3 ``VecEnv``)."""
    common = dict(learning_rate=config.learning_rate, batch_size=config.batch_size,
                  gamma=config.gamma, policy_kwargs={"net_arch": list(config.net_arch)},
                  seed=config.seed, verbose=0, device="cpu")
    if config.algo == "ppo":
        model = sb3.PPO("MlpPolicy", env, n_steps=config.n_steps, n_epochs=config.n_epochs,
                        gae_lambda=config.gae_lambda, clip_range=config.clip_range,
                        ent_coef=config.ent_coef, **common)
        return silence_logger(model)
    off_policy = dict(buffer_size=config.buffer_size, learning_starts=config.learning_starts,
                      train_freq=config.train_freq, gradient_steps=config.gradient_steps,
                      **common)
    if config.algo == "dqn":
        model = sb3.DQN("MlpPolicy", env, target_update_interval=config.target_update_interval,
                        exploration_fraction=config.exploration_fraction,
                        exploration_final_eps=config.exploration_final_eps, **off_policy)
        return silence_logger(model)
    cls = sb3.SAC if config.algo == "sac" else sb3.TD3
    return silence_logger(cls("MlpPolicy", env, tau=config.tau, **off_policy))


def silence_logger(model):
    """Give ``model`` a logger with no outputs, and return it.

    With ``verbose=0`` SB3's own logger writes nothing, but still creates an empty
    ``SB3-<date>`` folder in the temp directory at every ``learn``; a custom logger with
    no folder and no output formats stops that.
    """
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def train_deep(config: DeepConfig) -> DeepResult:
    """Train ``config.algo`` on ``config.n_envs`` carts for ``config.total_timesteps`` steps.

    The carts are one native vector env behind SB3's ``VecEnv`` API
    (:func:`cartpos.deep.make_envs.make_vec_env`).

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
    from cartpos.learn.trajectory import rollout

    t0 = time.perf_counter()
    # SB3 seeds the global generators; restore them so the caller's state is untouched.
    py_state, np_state = random.getstate(), np.random.get_state()  # noqa: NPY002
    torch_state, threads = torch.get_rng_state(), torch.get_num_threads()
    try:
        torch.set_num_threads(config.torch_threads)
        env = make_vec_env(config)
        model = build_model(config, env, sb3)
        model.learn(total_timesteps=config.total_timesteps)
        policy = DeepPolicy(model, config)
        greedy = rollout(policy, config.cart, config.integrator, config.horizon,
                         reward=config.reward)
    finally:
        random.setstate(py_state)
        np.random.set_state(np_state)  # noqa: NPY002
        torch.set_rng_state(torch_state)
        torch.set_num_threads(threads)
    return DeepResult(
        config=config,
        greedy=greedy,
        metrics=rollout_metrics(greedy, config.target, band=1.0),
        learning_curve=np.asarray(env.returns, dtype=np.float64),
        episode_lengths=np.asarray(env.lengths, dtype=np.int64),
        elapsed_s=time.perf_counter() - t0,
        trained_steps=int(model.num_timesteps),
        model=model,
    )


def train_dqn(config: DeepConfig) -> DeepResult:
    """Train DQN on the discrete voltage set (``config.algo`` is set to ``dqn``)."""
    return train_deep(config if config.algo == "dqn" else config.replace(algo="dqn"))


def train_ppo(config: DeepConfig) -> DeepResult:
    """Train PPO on the discrete voltage set (``config.algo`` is set to ``ppo``)."""
    return train_deep(config if config.algo == "ppo" else config.replace(algo="ppo"))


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
            if config.action_type == "discrete":
                action = int(rng.integers(0, len(config.voltages)))
            else:
                action = rng.uniform(-1.0, 1.0, size=1).astype(np.float32)
            _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    return np.asarray(env.returns, dtype=np.float64)

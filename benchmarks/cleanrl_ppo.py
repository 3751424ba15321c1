"""A CleanRL-style PPO (discrete actions), torch only, on ``gymnasium.make_vec``.

One flat :class:`Args` and one :func:`train` in the manner of CleanRL's ``ppo.py``, written
against the native vector env (``vectorization_mode="vector_entry_point"``) of
``cartpos/CartPositionVel-v0`` with :class:`cartpos.envs.wrappers.VectorScaleObservation`. The
environment runs in Gymnasium's ``SAME_STEP`` autoreset mode, so the step that ends an
episode returns the next episode's first observation; a truncated (not terminated) step
bootstraps from the value of its final observation (``info["final_obs"]``, scaled by the
wrapper).

Run ``python benchmarks/cleanrl_ppo.py [--seed S] [--total-timesteps N] ...`` (every field of
:class:`Args` is an option); it prints the greedy return from the paper's start.
``benchmarks/bench_learn.py`` runs it over seeds beside SB3.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import cartpos  # noqa: F401  (registers the environments)
from cartpos.envs.env import ENV_VEL_ID
from cartpos.envs.wrappers import ScaleObservation, VectorScaleObservation


@dataclass
class Args:
    """Every setting of one run (CleanRL's layout; the defaults are the recipe's)."""

    seed: int = 0
    """Seed of torch, of the environments' resets and of the action sampling."""
    env_id: str = ENV_VEL_ID
    """The environment (any cartpos id with a discrete action)."""
    reward: str = "sparse"
    """The reward (R3 by default)."""
    integrator: str = "euler"
    """The integrator (the paper's text, the default)."""
    x0_range: tuple[float, float] | None = (-10.0, 20.0)
    """Draw each training episode's start position from this range (m); None: rest at 0."""
    v0_range: tuple[float, float] | None = None
    """Draw each training episode's start velocity from this range (m/s)."""
    total_timesteps: int = 50_000
    """Environment steps, summed over the environments."""
    learning_rate: float = 1e-3
    """Adam step size (annealed linearly to 0 when ``anneal_lr``)."""
    anneal_lr: bool = False
    """Anneal the learning rate to 0 over the run (CleanRL's default: on)."""
    num_envs: int = 8
    """Environments stepped together (one native vector env)."""
    num_steps: int = 128
    """Steps per environment per rollout."""
    gamma: float = 0.8
    """Discount (the paper's is 0.9)."""
    gae_lambda: float = 0.95
    """GAE parameter."""
    num_minibatches: int = 4
    """Minibatches per epoch."""
    update_epochs: int = 10
    """Passes over each rollout."""
    clip_coef: float = 0.2
    """PPO's clipping parameter."""
    clip_vloss: bool = False
    """Clip the value loss as the policy's (CleanRL's default: on)."""
    ent_coef: float = 0.03
    """Entropy bonus coefficient (CleanRL's default: 0.01)."""
    vf_coef: float = 0.5
    """Value loss coefficient."""
    max_grad_norm: float = 0.5
    """Gradient norm clip."""
    hidden: int = 64
    """Width of the two hidden layers of the actor and of the critic."""
    torch_threads: int = 1
    """CPU threads of torch."""


def _layer(torch, n_in: int, n_out: int, std: float = 2 ** 0.5):
    layer = torch.nn.Linear(n_in, n_out)
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, 0.0)
    return layer


def make_agent(torch, n_obs: int, n_act: int, hidden: int):
    """Actor and critic MLPs (tanh, orthogonal init), as CleanRL's ``Agent``."""
    nn = torch.nn

    class Agent(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.critic = nn.Sequential(_layer(torch, n_obs, hidden), nn.Tanh(),
                                        _layer(torch, hidden, hidden), nn.Tanh(),
                                        _layer(torch, hidden, 1, 1.0))
            self.actor = nn.Sequential(_layer(torch, n_obs, hidden), nn.Tanh(),
                                       _layer(torch, hidden, hidden), nn.Tanh(),
                                       _layer(torch, hidden, n_act, 0.01))

        def value(self, x):
            return self.critic(x).squeeze(-1)

        def act(self, x, action=None):
            dist = torch.distributions.Categorical(logits=self.actor(x))
            if action is None:
                action = dist.sample()
            return action, dist.log_prob(action), dist.entropy(), self.value(x)

    return Agent()


def greedy_return(torch, agent, args: Args) -> float:
    """Return of the greedy (argmax) policy over one episode from the paper's start."""
    env = ScaleObservation(gym.make(args.env_id, reward=args.reward,
                                    integrator=args.integrator))
    obs, _ = env.reset(seed=args.seed)
    total, done = 0.0, False
    with torch.no_grad():
        while not done:
            logits = agent.actor(torch.as_tensor(obs[None]))
            obs, r, term, trunc, _ = env.step(int(logits.argmax(-1)[0]))
            total += float(r)
            done = term or trunc
    return total


def train(args: Args) -> dict:
    """Train PPO as ``args`` says; the greedy return, the steps and the wall time.

    Returns
    -------
    dict
        ``{"greedy_return", "steps", "wall_s", "episodes", "args"}``.
    """
    import torch
    from gymnasium.vector import AutoresetMode

    t0 = time.perf_counter()
    threads = torch.get_num_threads()
    torch.set_num_threads(args.torch_threads)
    try:
        torch.manual_seed(args.seed)
        envs = VectorScaleObservation(gym.make_vec(
            args.env_id, num_envs=args.num_envs, vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP, reward=args.reward,
            integrator=args.integrator, x0_range=args.x0_range, v0_range=args.v0_range))
        n, T = args.num_envs, args.num_steps
        n_obs = envs.single_observation_space.shape[0]
        agent = make_agent(torch, n_obs, int(envs.single_action_space.n), args.hidden)
        opt = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)
        batch = n * T
        minibatch = batch // args.num_minibatches
        iterations = -(-args.total_timesteps // batch)
        obs_buf = torch.zeros((T, n, n_obs))
        act_buf = torch.zeros((T, n), dtype=torch.long)
        logp_buf, rew_buf, done_buf, val_buf = (torch.zeros((T, n)) for _ in range(4))
        next_obs = torch.as_tensor(envs.reset(seed=args.seed)[0])
        next_done = torch.zeros(n)
        gen = torch.Generator().manual_seed(args.seed)
        episodes = 0
        for it in range(iterations):
            if args.anneal_lr:
                opt.param_groups[0]["lr"] = args.learning_rate * (1.0 - it / iterations)
            for t in range(T):
                obs_buf[t], done_buf[t] = next_obs, next_done
                with torch.no_grad():
                    action, logp, _, value = agent.act(next_obs)
                act_buf[t], logp_buf[t], val_buf[t] = action, logp, value
                obs, reward, term, trunc, info = envs.step(action.numpy())
                reward = torch.as_tensor(reward, dtype=torch.float32)
                cut = np.flatnonzero(trunc & ~term)
                if cut.size:  # bootstrap a time-limit cut from its final observation
                    final = np.stack([info["final_obs"][i] for i in cut])
                    with torch.no_grad():
                        v_final = agent.value(torch.as_tensor(final))
                    reward[torch.as_tensor(cut)] += args.gamma * v_final
                rew_buf[t] = reward
                next_obs = torch.as_tensor(obs)
                next_done = torch.as_tensor(term | trunc, dtype=torch.float32)
                episodes += int((term | trunc).sum())
            with torch.no_grad():  # GAE
                next_value = agent.value(next_obs)
                adv = torch.zeros_like(rew_buf)
                last = torch.zeros(n)
                for t in reversed(range(T)):
                    nonterminal = 1.0 - (next_done if t == T - 1 else done_buf[t + 1])
                    nv = next_value if t == T - 1 else val_buf[t + 1]
                    delta = rew_buf[t] + args.gamma * nv * nonterminal - val_buf[t]
                    last = delta + args.gamma * args.gae_lambda * nonterminal * last
                    adv[t] = last
                ret = adv + val_buf
            b_obs, b_act = obs_buf.reshape(batch, n_obs), act_buf.reshape(batch)
            b_logp, b_adv = logp_buf.reshape(batch), adv.reshape(batch)
            b_ret, b_val = ret.reshape(batch), val_buf.reshape(batch)
            for _ in range(args.update_epochs):
                perm = torch.randperm(batch, generator=gen)
                for start in range(0, batch, minibatch):
                    mb = perm[start:start + minibatch]
                    _, logp, entropy, value = agent.act(b_obs[mb], b_act[mb])
                    ratio = (logp - b_logp[mb]).exp()
                    a = b_adv[mb]
                    a = (a - a.mean()) / (a.std() + 1e-8)
                    pg = torch.max(-a * ratio,
                                   -a * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef))
                    v_loss = (value - b_ret[mb]) ** 2
                    if args.clip_vloss:
                        v_clip = b_val[mb] + (value - b_val[mb]).clamp(-args.clip_coef,
                                                                       args.clip_coef)
                        v_loss = torch.max(v_loss, (v_clip - b_ret[mb]) ** 2)
                    v_loss = 0.5 * v_loss.mean()
                    loss = pg.mean() - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
                    opt.zero_grad()
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                    opt.step()
        envs.close()
        g = greedy_return(torch, agent, args)
    finally:
        torch.set_num_threads(threads)
    return {"greedy_return": g, "steps": iterations * batch, "episodes": episodes,
            "wall_s": time.perf_counter() - t0, "args": dataclasses.asdict(args)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if "tuple" in str(f.type):
            parser.add_argument(flag, type=float, nargs=2, default=f.default)
        elif f.type == "bool":
            parser.add_argument(flag, type=lambda s: s.lower() in ("1", "true", "yes"),
                                default=f.default)
        else:
            kind = {"int": int, "float": float}.get(f.type, str)
            parser.add_argument(flag, type=kind, default=f.default)
    args = Args(**vars(parser.parse_args(argv)))
    print(json.dumps(train(args)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

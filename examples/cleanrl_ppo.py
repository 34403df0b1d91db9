"""CleanRL-style single-file PPO (continuous actions) on a gymnasium vector env shaped by the learned reward.

After CleanRL's ``ppo_continuous_action.py`` (its gymnasium 1.x version): the same agent, GAE, clipped objective
and wrapper stack (ClipAction, NormalizeObservation, TransformObservation, NormalizeReward, TransformReward,
RecordEpisodeStatistics), here as gymnasium's *vector* wrappers over :class:`PBRSVectorWrapper`, which shapes
all sub-envs in one encoder pass per step. Gymnasium's default ``AutoresetMode.NEXT_STEP`` (which its vector
observation wrappers require) spends one step resetting a finished sub-env; that step is no transition, so it is
masked out of GAE and the losses, and a truncated episode bootstraps from its real last observation (CleanRL
counts both as ordinary steps). Episode statistics are of the shaped reward, the reward the agent learns from.

  python examples/cleanrl_ppo.py --task window-close-v3 --head runs/cpu-rl/run/best --num-envs 8

The envs are ``gym.make_vec`` of the registered shaped id, the drop-in path: one encoder pass per vector step,
sub-env i of ``reset(seed=s)`` seeded ``s + i``; shaping defaults (scale, gamma) are the library's.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import asdict, dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import rewarding_dino_gym  # noqa: E402,F401  (registers RewardingDINO/*)
from rewarding_dino_gym.common.defaults import DEFAULT_GAMMA, DEFAULT_SCALE  # noqa: E402


@dataclass
class Args:
    task: str = "window-close-v3"
    head: str | None = None  # a reward head (directory, shipped name, hub repo); default: the shipped one
    prompt: str | None = None
    scale: float = DEFAULT_SCALE
    seed: int = 1
    total_timesteps: int = 100_000
    num_envs: int = 4
    num_steps: int = 256  # per env per rollout
    vectorization: str = "sync"  # sync | async (renders in worker processes)
    max_episode_steps: int = 500  # Meta-World's
    learning_rate: float = 3e-4
    gamma: float = DEFAULT_GAMMA  # the learner's discount, and so the shaping's
    gae_lambda: float = 0.95
    num_minibatches: int = 32
    update_epochs: int = 10
    clip_coef: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5


def make_envs(a: Args) -> gym.vector.VectorEnv:
    from rewarding_dino_gym.registration import env_id

    envs = gym.make_vec(env_id(a.task), num_envs=a.num_envs, head=a.head, prompt=a.prompt, gamma=a.gamma,
                        scale=a.scale, vector_strategy=a.vectorization, max_episode_steps=a.max_episode_steps)
    V = gym.wrappers.vector  # noqa: N806  (CleanRL's stack, vectorised)
    envs = V.RecordEpisodeStatistics(envs)  # of the shaped reward: what the agent gets
    envs = V.ClipAction(envs)
    envs = V.NormalizeObservation(envs)
    envs = V.TransformObservation(envs, lambda obs: np.clip(obs, -10, 10), envs.single_observation_space)
    envs = V.NormalizeReward(envs, gamma=a.gamma)
    return V.TransformReward(envs, lambda r: np.clip(r, -10, 10))


def make_agent(obs_dim: int, act_dim: int):
    import torch
    from torch import nn

    def layer(i: int, o: int, std: float = float(np.sqrt(2))) -> nn.Linear:
        lin = nn.Linear(i, o)
        nn.init.orthogonal_(lin.weight, std)
        nn.init.zeros_(lin.bias)
        return lin

    class Agent(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.critic = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
            self.actor_mean = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(),
                                            layer(64, act_dim, 0.01))
            self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

        def get_value(self, x):
            return self.critic(x)

        def get_action_and_value(self, x, action=None):
            mean = self.actor_mean(x)
            dist = torch.distributions.Normal(mean, self.actor_logstd.expand_as(mean).exp())
            if action is None:
                action = dist.sample()
            return action, dist.log_prob(action).sum(1), dist.entropy().sum(1), self.critic(x)

    return Agent()


def train(a: Args) -> dict:
    """Runs PPO; returns the finished episodes' shaped returns and success flags, and the steps done."""
    import torch

    torch.manual_seed(a.seed)
    envs = make_envs(a)
    obs_dim = int(np.prod(envs.single_observation_space.shape))
    act_dim = int(np.prod(envs.single_action_space.shape))
    agent = make_agent(obs_dim, act_dim)
    optimizer = torch.optim.Adam(agent.parameters(), lr=a.learning_rate, eps=1e-5)
    batch = a.num_envs * a.num_steps
    minibatch = batch // a.num_minibatches
    buf = {k: torch.zeros((a.num_steps, a.num_envs, *shape)) for k, shape in
           (("obs", (obs_dim,)), ("actions", (act_dim,)), ("logprobs", ()), ("rewards", ()), ("terms", ()),
            ("dones", ()), ("valid", ()), ("values", ()))}
    next_obs = torch.as_tensor(envs.reset(seed=a.seed)[0], dtype=torch.float32)
    resetting = torch.zeros(a.num_envs)  # sub-envs whose next step is gymnasium's NEXT_STEP reset
    episodes: list[dict] = []
    step, t0 = 0, time.perf_counter()
    for iteration in range(1, a.total_timesteps // batch + 1):
        optimizer.param_groups[0]["lr"] = a.learning_rate * (1.0 - (iteration - 1) / (a.total_timesteps // batch))
        for t in range(a.num_steps):
            step += a.num_envs
            buf["obs"][t], buf["valid"][t] = next_obs, 1.0 - resetting
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            buf["values"][t], buf["actions"][t], buf["logprobs"][t] = value.flatten(), action, logprob
            obs, reward, term, trunc, info = envs.step(action.numpy())
            buf["rewards"][t] = torch.as_tensor(reward, dtype=torch.float32)
            buf["terms"][t] = torch.as_tensor(term, dtype=torch.float32)
            resetting = buf["dones"][t] = torch.as_tensor(np.logical_or(term, trunc), dtype=torch.float32)
            next_obs = torch.as_tensor(obs, dtype=torch.float32)
            for i in np.flatnonzero(info.get("_episode", [])):
                success = bool(info.get("success", np.zeros(a.num_envs))[i])
                episodes.append({"step": step, "return": float(info["episode"]["r"][i]), "success": success})
        _update(a, agent, optimizer, buf, next_obs, batch, minibatch)
        if episodes:
            recent = episodes[-a.num_envs:]
            print(f"step {step}: shaped return {np.mean([e['return'] for e in recent]):.2f}, success "
                  f"{np.mean([e['success'] for e in recent]):.0%}, {step / (time.perf_counter() - t0):.0f} steps/s",
                  flush=True)
    envs.close()
    return {"episodes": episodes, "steps": step, "args": asdict(a)}


def _update(a: Args, agent, optimizer, buf: dict, next_obs, batch: int, minibatch: int) -> None:
    import torch

    with torch.no_grad():  # GAE over real transitions only; values[t + 1] is V of the obs step t returned
        next_value = agent.get_value(next_obs).reshape(1, -1)
        adv = torch.zeros_like(buf["rewards"])
        last = torch.zeros(a.num_envs)
        for t in reversed(range(a.num_steps)):
            value_next = next_value if t == a.num_steps - 1 else buf["values"][t + 1]
            delta = buf["rewards"][t] + a.gamma * value_next * (1.0 - buf["terms"][t]) - buf["values"][t]
            adv[t] = last = (delta + a.gamma * a.gae_lambda * (1.0 - buf["dones"][t]) * last) * buf["valid"][t]
        returns = adv + buf["values"]
    b = {k: v.reshape(batch, *v.shape[2:]) for k, v in buf.items()}
    b_adv, b_ret = adv.reshape(-1), returns.reshape(-1)
    for _ in range(a.update_epochs):
        for idx in np.array_split(np.random.permutation(batch), batch // minibatch):
            w = b["valid"][idx]
            if w.sum() == 0:
                continue
            mean = lambda x, w=w: (x * w).sum() / w.sum()  # the reset steps are no transitions
            _, newlogprob, entropy, newvalue = agent.get_action_and_value(b["obs"][idx], b["actions"][idx])
            ratio = (newlogprob - b["logprobs"][idx]).exp()
            mb_adv = b_adv[idx]
            mb_adv = (mb_adv - mean(mb_adv)) / (mean((mb_adv - mean(mb_adv)) ** 2).sqrt() + 1e-8)
            pg_loss = mean(torch.max(-mb_adv * ratio, -mb_adv * ratio.clamp(1 - a.clip_coef, 1 + a.clip_coef)))
            v_loss = 0.5 * mean((newvalue.view(-1) - b_ret[idx]) ** 2)
            loss = pg_loss - a.ent_coef * mean(entropy) + a.vf_coef * v_loss
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(agent.parameters(), a.max_grad_norm)
            optimizer.step()


def parse() -> Args:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        p.add_argument(f"--{name.replace('_', '-')}", type=type(default) if default is not None else str,
                       default=default)
    return Args(**vars(p.parse_args()))


if __name__ == "__main__":
    result = train(parse())
    eps = result["episodes"]
    print(f"{result['steps']} steps, {len(eps)} episodes, success in the last 10: "
          f"{np.mean([e['success'] for e in eps[-10:]]) if eps else float('nan'):.0%}")

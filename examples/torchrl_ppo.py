"""A short TorchRL PPO loop on a Meta-World task shaped by the learned reward model (extra ``[torchrl]``).

``rewarding_dino_gym.PBRSTransform.from_env_fns`` batches your env factories in a ``SerialEnv`` and adds the shaping
inside ``env.step``: one encoder pass scores every sub-env's views, the next tensordict holds the shaped ``reward``,
the env's own ``original_reward``, ``rdino_potential`` and ``rdino_shaping``. A ``torchrl.collectors.Collector``
fills batches from it with a small tanh-Gaussian policy, GAE computes the advantages and ``ClipPPOLoss`` the
update, the loop TorchRL's PPO tutorial uses.

  python examples/torchrl_ppo.py --task window-close-v3 --num-envs 4 --total-frames 100000
  python examples/torchrl_ppo.py --head runs/cpu-rl/run/best   # a head you trained (rdino train)
"""

from __future__ import annotations

import argparse
import os
from dataclasses import asdict, dataclass
from functools import partial
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: render without a display

import torch  # noqa: E402
from tensordict.nn import NormalParamExtractor, TensorDictModule  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.envs import DoubleToFloat, TransformedEnv  # noqa: E402
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator  # noqa: E402
from torchrl.objectives import ClipPPOLoss  # noqa: E402
from torchrl.objectives.value import GAE  # noqa: E402

from rewarding_dino_gym import PBRSTransform  # noqa: E402
from rewarding_dino_gym.common.defaults import DEFAULT_GAMMA, DEFAULT_SCALE  # noqa: E402
from rewarding_dino_gym.hub.load import model_for_task
from rewarding_dino_gym.tasks.catalogue import default_prompt  # noqa: E402
from rewarding_dino_gym.tasks.factory import make_task_env  # noqa: E402


@dataclass
class Args:
    task: str = "window-close-v3"
    head: str | None = None  # a reward head (directory, shipped name, hub repo); default: the shipped one
    scale: float = DEFAULT_SCALE
    gamma: float = DEFAULT_GAMMA  # the learner's discount, and so the shaping's
    num_envs: int = 4
    max_episode_steps: int = 500  # Meta-World's time limit
    frames_per_batch: int = 2048  # over all envs
    total_frames: int = 100_000
    epochs: int = 10
    minibatch: int = 64
    hidden: int = 64
    lr: float = 3e-4
    seed: int = 0


def make_env(a: Args) -> TransformedEnv:
    """``num_envs`` shaped sub-envs (sub-env i seeded ``seed + i``), observations as float32 for the networks."""
    model = model_for_task(a.task, a.head)  # warns if the head was not trained on the task
    fns = [partial(make_task_env, a.task, seed=a.seed + i, max_episode_steps=a.max_episode_steps)
           for i in range(a.num_envs)]
    env = PBRSTransform.from_env_fns(fns, model, default_prompt(a.task), gamma=a.gamma, scale=a.scale)
    env.append_transform(DoubleToFloat())  # Meta-World's observations are float64
    return env


def make_agent(env: TransformedEnv, hidden: int) -> tuple[ProbabilisticActor, ValueOperator]:
    """A tanh-Gaussian actor and a value network, each a two-layer MLP on the observation."""
    spec = env.action_spec_unbatched
    act_dim = spec.shape[-1]
    net = nn.Sequential(MLP(out_features=2 * act_dim, num_cells=[hidden, hidden], activation_class=nn.Tanh),
                        NormalParamExtractor())
    actor = ProbabilisticActor(TensorDictModule(net, in_keys=["observation"], out_keys=["loc", "scale"]),
                               spec=spec, in_keys=["loc", "scale"], distribution_class=TanhNormal,
                               distribution_kwargs={"low": spec.space.low, "high": spec.space.high},
                               return_log_prob=True)
    critic = ValueOperator(MLP(out_features=1, num_cells=[hidden, hidden], activation_class=nn.Tanh),
                           in_keys=["observation"])
    with torch.no_grad():  # the lazy layers take their input size from one reset
        td = env.fake_tensordict()
        actor(td)
        critic(td)
    return actor, critic


def train(a: Args) -> list[dict[str, Any]]:
    """PPO for ``a.total_frames`` frames; per batch: frames so far, mean shaped and env reward, success rate."""
    torch.manual_seed(a.seed)
    env = make_env(a)
    actor, critic = make_agent(env, a.hidden)
    collector = Collector(env, actor, frames_per_batch=a.frames_per_batch, total_frames=a.total_frames,
                          auto_register_policy_transforms=True)  # TorchRL 0.16's default, silences its warning
    advantage = GAE(gamma=a.gamma, lmbda=0.95, value_network=critic, average_gae=True)
    loss_fn = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=1e-4)
    optim = torch.optim.Adam(loss_fn.parameters(), a.lr)
    history, frames = [], 0
    for batch in collector:  # (num_envs, frames_per_batch // num_envs), time last
        with torch.no_grad():
            advantage(batch)
        flat = batch.reshape(-1)
        for _ in range(a.epochs):
            for idx in torch.randperm(flat.numel()).split(a.minibatch):
                losses = loss_fn(flat[idx])
                loss = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
                optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(loss_fn.parameters(), 1.0)
                optim.step()
        collector.update_policy_weights_()
        frames += batch.numel()
        history.append({"frames": frames, "shaped_reward": batch["next", "reward"].mean().item(),
                        "env_reward": batch["next", "original_reward"].mean().item(),
                        "success": batch["next", "rdino_success"].float().mean().item()})
        print(" ".join(f"{k} {v:.3g}" for k, v in history[-1].items()), flush=True)
    collector.shutdown()  # closes the env too
    return history


def parse(argv: list[str] | None = None) -> Args:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        p.add_argument(f"--{name.replace('_', '-')}", type=type(default) if default is not None else str,
                       default=default)
    return Args(**vars(p.parse_args(argv)))


if __name__ == "__main__":
    train(parse())

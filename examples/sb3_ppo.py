"""PPO (Stable-Baselines3) on a Meta-World task whose sparse success reward is shaped by the learned reward model.

The env is ``gym.make_vec`` of the registered shaped id (``RewardingDINO/<task>``): its sub-envs are rendered and
scored in one encoder pass per vector step. SB3 resets a finished sub-env within the step, so the vector env
autoresets ``SAME_STEP``, and ``rewarding_dino_gym.SB3VecEnv`` presents it to SB3 (``PPO(seed=s)`` seeds sub-env i
with s + i). ``VecMonitor`` logs the episode return of the shaped reward (the one PPO learns from) and whether the
episode succeeded.

  python examples/sb3_ppo.py --task drawer-open-v3 --num-envs 4 --steps 100000
  python examples/sb3_ppo.py --head runs/cpu-rl/run/best          # a head you trained (rdino train)
  python examples/sb3_ppo.py --potential analytic                    # the env's own reward as phi: no model

With your own env factories instead of a registered id, the SB3 VecEnvWrapper does the same:
``rewarding_dino_gym.PBRSVecEnvWrapper.from_env_fns(env_fns, n, model, prompt)``. The runner behind the committed RL
results (evaluation, resume, settings files) is ``research/ppo.py``.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import asdict, dataclass
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: render without a display

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import VecMonitor  # noqa: E402

import rewarding_dino_gym  # noqa: E402  (registers RewardingDINO/*)
from rewarding_dino_gym.registration import env_id  # noqa: E402


@dataclass
class Args:
    task: str = "window-close-v3"
    head: str | None = None  # a reward head (directory, shipped name, hub repo); default: the shipped one
    potential: str = "model"  # model (the learned potential) | analytic (the env's normalised dense reward)
    num_envs: int = 4
    steps: int = 100_000
    n_steps: int = 512  # PPO's rollout per env (x num_envs samples per update)
    batch_size: int = 64
    max_episode_steps: int = 500  # Meta-World's time limit
    seed: int = 0
    out: Path = Path("runs/sb3_ppo/model.zip")


def make_env(a: Args) -> VecMonitor:
    """``num_envs`` shaped sub-envs as an SB3 VecEnv."""
    kwargs = {"potential": "analytic"} if a.potential == "analytic" else {"head": a.head}
    # env_id("window-close-v3") is "RewardingDINO/window-close-v3" (pick-cube's and your own tasks' ids end in -v0)
    envs = gym.make_vec(env_id(a.task), a.num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, max_episode_steps=a.max_episode_steps, **kwargs)
    # outside the shaping, so the logged return is the shaped one; "success" of the episode's last step beside it
    return VecMonitor(rewarding_dino_gym.SB3VecEnv(envs), info_keywords=("success",))


def train(a: Args) -> PPO:
    """Train, save the policy to ``a.out`` and print the last episodes' shaped return and success rate."""
    env = make_env(a)
    model = PPO("MlpPolicy", env, n_steps=a.n_steps, batch_size=a.batch_size, seed=a.seed, device="cpu", verbose=1)
    model.learn(total_timesteps=a.steps)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    model.save(a.out)
    episodes = list(model.ep_info_buffer)  # SB3 keeps the last 100 episodes VecMonitor logged
    if episodes:
        print(f"last {len(episodes)} episodes: shaped return {np.mean([e['r'] for e in episodes]):.2f}, "
              f"success {np.mean([e['success'] for e in episodes]):.0%}; policy saved to {a.out}")
    env.close()
    return model


def parse(argv: list[str] | None = None) -> Args:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        p.add_argument(f"--{name.replace('_', '-')}", type=type(default) if default is not None else str,
                       default=default)
    a = Args(**vars(p.parse_args(argv)))
    if a.potential not in ("model", "analytic"):
        p.error(f"--potential must be 'model' or 'analytic', got {a.potential!r}")
    return a


if __name__ == "__main__":
    train(parse())

"""Train SB3 PPO (default hyperparameters) on a Meta-World task with one of four reward modes.

Reward modes:
  sparse           Meta-World's binary success                      RewardingDINO/<task>-sparse-v3
  dense            Meta-World's analytic dense reward               Meta-World/MT1
  shaped           success + PBRS with the learned reward model     RewardingDINO/<task>-v3 (weights=...)
  shaped-analytic  success + PBRS with phi = analytic reward / 10   RewardingDINO/<task>-v3 (potential="analytic")

Every --eval-freq steps: --eval-episodes deterministic rollouts on a separate env; a rollout counts as solved if
`success` occurs at any step. Training stops once all evaluation rollouts are solved. Logs: TensorBoard (SB3) and
a CSV of evaluations in --out.

  python examples/train_ppo.py --task window-close-v3 --mode dense --seed 0 --steps 1000000
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402

import rewarding_dino_gym  # noqa: E402,F401  (registers RewardingDINO/*)

MODES = ("sparse", "dense", "shaped", "shaped-analytic")


@dataclass
class Args:
    task: str = "window-close-v3"
    mode: str = "dense"
    seed: int = 0
    steps: int = 1_000_000
    eval_freq: int = 50_000
    eval_episodes: int = 10
    scale: float = 1.0  # shaping scale (shaped modes)
    weights: str | None = None  # reward model directory (shaped mode); default: the shipped one
    prompt: str | None = None
    n_steps: int = 2048  # PPO rollout length (SB3 default); tiny values for smoke tests
    batch_size: int = 64
    out: Path = Path("runs/ppo")


def make_env(a: Args, seed: int) -> gym.Env:
    if a.mode == "sparse":
        return gym.make(f"RewardingDINO/{a.task.removesuffix('-v3')}-sparse-v3", seed=seed)
    if a.mode == "dense":
        from rewarding_dino_gym.envs import make_metaworld_env

        return make_metaworld_env(a.task, seed=seed)
    kwargs = {"potential": "analytic"} if a.mode == "shaped-analytic" else {"weights": a.weights, "prompt": a.prompt}
    return gym.make(f"RewardingDINO/{a.task.removesuffix('-v3')}-v3", seed=seed, scale=a.scale, **kwargs)


def evaluate(model, env: gym.Env, episodes: int) -> float:
    """Fraction of deterministic rollouts in which `success` occurs at any step."""
    solved = 0
    for _ in range(episodes):
        obs, _ = env.reset()
        done, success = False, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            success = success or bool(info.get("success", False))
            done = term or trunc or success
        solved += success
    return solved / episodes


def train(a: Args) -> list[dict]:
    import torch
    from stable_baselines3 import PPO

    if a.mode != "shaped":
        torch.set_num_threads(1)  # a 64-unit MLP runs fastest on one thread; leaves the other core free
    from stable_baselines3.common.callbacks import BaseCallback

    if a.mode not in MODES:
        raise ValueError(f"unknown mode {a.mode!r}; choose from {MODES}")
    run = f"{a.task}_{a.mode}_s{a.seed}" + (f"_x{a.scale:g}" if a.mode.startswith("shaped") else "")
    a.out.mkdir(parents=True, exist_ok=True)
    env = make_env(a, a.seed)
    eval_env = gym.make(f"RewardingDINO/{a.task.removesuffix('-v3')}-sparse-v3", seed=10_000 + a.seed)
    model = PPO("MlpPolicy", env, seed=a.seed, n_steps=a.n_steps, batch_size=a.batch_size, verbose=0,
                tensorboard_log=str(a.out / "tb"))
    rows: list[dict] = []
    csv_path = a.out / f"{run}.csv"
    t0 = time.perf_counter()

    class Eval(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % a.eval_freq:
                return True
            solved = evaluate(self.model, eval_env, a.eval_episodes)
            rows.append({**{k: str(v) for k, v in asdict(a).items() if k in ("task", "mode", "seed", "scale")},
                         "steps": self.num_timesteps, "solved_fraction": solved,
                         "seconds": round(time.perf_counter() - t0, 1)})
            with open(csv_path, "w", newline="") as f:  # rewritten whole: a crash keeps every finished eval
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
            print(f"[{run}] {self.num_timesteps} steps: solved {solved:.0%}", flush=True)
            return solved < 1.0

    model.learn(total_timesteps=a.steps, callback=Eval(), tb_log_name=run)
    env.close()
    eval_env.close()
    return rows


def parse() -> Args:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, default in asdict(Args()).items():
        kind = type(default) if default is not None else str
        p.add_argument(f"--{name.replace('_', '-')}", type=kind if kind is not bool else str, default=default)
    ns = p.parse_args()
    return Args(**{**vars(ns), "out": Path(ns.out)})


if __name__ == "__main__":
    rows = train(parse())
    first = next((r["steps"] for r in rows if r["solved_fraction"] >= 1.0), None)
    final = f"{rows[-1]['solved_fraction']:.0%}" if rows else "-"
    print(f"first solved (all eval rollouts) at: {first or 'not solved'}; final {final}")

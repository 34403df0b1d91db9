"""Shaping wrapper cost at 224 px with 2 views (surrogate ViT-S/16 weights; speed does not depend on them).

1. One PBRSRewardWrapper step vs its floor (env.step + 2 fast renders + one encoder pass over 2 images + head);
   goal: ratio <= 1.10.
2. 8 envs: PBRSVecEnvWrapper (one encoder pass over 16 images per VecEnv step) vs 8 single-env wrappers,
   time per env step; goal: ratio <= 0.55.

Usage: python benchmarks/bench_wrapper.py [--size 224] [--steps 20] [--envs 8] [--fp32] [--device cpu|cuda]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table  # noqa: E402

from rewarding_dino_gym.envs import make_metaworld_env  # noqa: E402
from rewarding_dino_gym.model import RewardModel, RewardModelConfig  # noqa: E402
from rewarding_dino_gym.render import MultiViewRenderer, RenderSpec  # noqa: E402
from rewarding_dino_gym.shaping import PBRSRewardWrapper  # noqa: E402
from rewarding_dino_gym.vec_shaping import make_shaped_vec_env  # noqa: E402

TASK, PROMPT = "drawer-open-v3", "open the drawer"


def per_step(fn, steps: int) -> float:
    fn()  # warm-up
    t = time.perf_counter()
    for _ in range(steps):
        fn()
    return (time.perf_counter() - t) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--fp32", action="store_true")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    cfg = RewardModelConfig(image_size=args.size, render=RenderSpec(width=args.size, height=args.size))
    model = RewardModel.from_config(cfg, device=args.device, bf16=not args.fp32)
    rng = np.random.default_rng(0)

    env = PBRSRewardWrapper(make_metaworld_env(TASK, seed=0), model, prompt=PROMPT)
    env.reset()
    t_wrapped = per_step(lambda: env.step(rng.uniform(-1, 1, 4)), args.steps)
    raw = make_metaworld_env(TASK, seed=1)
    raw.reset()
    renderer = MultiViewRenderer(cfg.render)
    goal = model.goal_embedding(PROMPT)

    def floor() -> None:
        raw.step(rng.uniform(-1, 1, 4))
        frames = renderer.render(raw)
        with torch.inference_mode():
            model.head(model.encode_views([f[None] for f in frames]), goal)

    t_floor = per_step(floor, args.steps)

    singles = [PBRSRewardWrapper(make_metaworld_env(TASK, seed=10 + i), model, prompt=PROMPT) for i in range(args.envs)]
    for e in singles:
        e.reset()
    t_singles = per_step(lambda: [e.step(rng.uniform(-1, 1, 4)) for e in singles], max(2, args.steps // 4))
    venv = make_shaped_vec_env([lambda i=i: make_metaworld_env(TASK, seed=20 + i) for i in range(args.envs)],
                               args.envs, model, PROMPT)
    venv.reset()
    actions = rng.uniform(-1, 1, (args.envs, 4)).astype(np.float32)
    t_batched = per_step(lambda: venv.step(actions), max(2, args.steps // 4))
    prec = "fp32" if args.fp32 else "bf16"
    print(f"# Shaping wrapper, {args.size} px, 2 views, {prec} — {machine()}\n")
    print(table(["measure", "ms per env step", "reference (ms)", "ratio", "goal"], [
        ["PBRSRewardWrapper.step", f"{1e3 * t_wrapped:.1f}", f"{1e3 * t_floor:.1f} (floor)",
         f"{t_wrapped / t_floor:.2f}", "<= 1.10"],
        [f"{args.envs} envs batched (PBRSVecEnvWrapper)", f"{1e3 * t_batched / args.envs:.1f}",
         f"{1e3 * t_singles / args.envs:.1f} ({args.envs} single wrappers)", f"{t_batched / t_singles:.2f}",
         "<= 0.55"],
    ]))


if __name__ == "__main__":
    main()

"""``rdino smoke``: render one task state (Meta-World or pick-cube) from two cameras and score it with a model."""

from __future__ import annotations

import argparse
import time
import warnings

from rewarding_dino_gym.model.encoders import SurrogateEncoderWarning
from rewarding_dino_gym.model.reward_model import RewardModel, RewardModelConfig
from rewarding_dino_gym.registration import register_head_tasks
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer, RenderSpec
from rewarding_dino_gym.tasks.catalogue import is_builtin
from rewarding_dino_gym.tasks.factory import make_task_env


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", default="drawer-open-v3")
    p.add_argument("--prompt", default="open the drawer")
    p.add_argument("--weights", default=None, help="model directory (default: a fresh head on the surrogate encoder)")
    p.add_argument("--size", type=int, default=224)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trust-remote-code", action="store_true",
                   help="let --weights' recorded task specs (a --task of your own that the head was trained on) "
                        "import the code they name; without it only this package's tasks and registered ids resolve")


def run(args: argparse.Namespace) -> int:

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SurrogateEncoderWarning)
        if args.weights:
            model = RewardModel.from_pretrained(args.weights)
        else:
            cfg = RewardModelConfig(image_size=args.size, seed=args.seed,
                                    render=RenderSpec(width=args.size, height=args.size))
            model = RewardModel.from_config(cfg)
    if model.surrogate:
        print("NOTE: surrogate encoder (seeded random-init ViT-S/16, not pretrained DINOv3)")
    if args.weights and not is_builtin(args.task):  # a task of the user's own that the head recorded
        register_head_tasks(args.weights, trust_remote_code=args.trust_remote_code)
    env = make_task_env(args.task, seed=args.seed)
    try:
        env.reset(seed=args.seed)
        frames = MultiViewRenderer(model.config.render).render(env)
        score = model.score([f[None] for f in frames], args.prompt)[0]
    finally:
        env.close()
    cams = ", ".join(f"{c} {f.shape[1]}x{f.shape[0]}" for c, f in zip(model.config.render.cameras, frames))
    print(f"task={args.task} views=[{cams}] prompt={args.prompt!r} score={score:.4f} "
          f"encoder={model.image_encoder.fingerprint} ({time.perf_counter() - t0:.1f} s)")
    return 0

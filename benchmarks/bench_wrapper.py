"""Shaping wrapper cost with 2 views (surrogate ViT-S/16 weights; speed does not depend on them), in one run:

1. One PBRSRewardWrapper step vs its floor (env.step + 2 fast renders + one encoder pass over 2 images + head);
   goal: ratio <= 1.10.
2. N batched envs (PBRSVecEnvWrapper: one encoder pass over 2N images per VecEnv step) over DummyVecEnv (renders
   in turn) and SubprocVecEnv (each worker renders its own views in parallel), N in --envs, time per env step vs
   the single-env wrapper; goal at the CPU-RL configuration (64 px, 4-block surrogate, the ``cpu-rl`` preset):
   8 envs <= 0.55 of the single wrapper. At 224 px (the product's resolution) it is reported.

3. The same at simplified visual meshes (``RenderSpec.mesh_keep``, a third field: ``64:4:0.2``), beside the full
   meshes in the same run; goal: 8 Subproc envs at the RL configuration <= 0.5 of the full-mesh per-env step.
   ``async`` rows are gymnasium's AsyncVectorEnv under the batched PBRSVectorWrapper (``gym.make_vec``'s path).

Usage: python benchmarks/bench_wrapper.py [--configs 224:12 64:4 64:4:0.2] [--steps 20] [--envs 2 4 8]
       [--precision auto|bf16|fp32] [--device cpu|cuda]   (SIZE:DEPTH[:MESH_KEEP], depth 12 = the full ViT-S/16)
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

from rewarding_dino_gym.model.encoders import EncoderSpec  # noqa: E402
from rewarding_dino_gym.model.precision import PRECISIONS, resolve_precision  # noqa: E402
from rewarding_dino_gym.model.reward_model import RewardModel, RewardModelConfig  # noqa: E402
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer, RenderSpec  # noqa: E402
from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper  # noqa: E402
from rewarding_dino_gym.shaping.sb3 import PBRSVecEnvWrapper  # noqa: E402
from rewarding_dino_gym.tasks.factory import make_metaworld_env  # noqa: E402

TASK, PROMPT = "window-close-v3", "close the window"
FULL_DEPTH = 12


def per_step(fn, steps: int) -> float:
    fn()  # warm-up
    t = time.perf_counter()
    for _ in range(steps):
        fn()
    return (time.perf_counter() - t) / steps


def single_and_floor(model: RewardModel, steps: int, rng: np.random.Generator) -> tuple[float, float]:
    env = PBRSRewardWrapper(make_metaworld_env(TASK, seed=0), model, prompt=PROMPT)
    env.reset()
    t_wrapped = per_step(lambda: env.step(rng.uniform(-1, 1, 4)), steps)
    raw = make_metaworld_env(TASK, seed=1)
    raw.reset()
    renderer = MultiViewRenderer(model.config.render)
    goal = model.goal_embedding(PROMPT)

    def floor() -> None:
        raw.step(rng.uniform(-1, 1, 4))
        frames = renderer.render(raw)
        with torch.inference_mode():
            model.head(model.encode_views([f[None] for f in frames]), goal)

    return t_wrapped, per_step(floor, steps)


def batched(model: RewardModel, n: int, vec: str, steps: int, rng: np.random.Generator) -> float:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if vec == "async":
        return batched_gymnasium(model, n, steps, rng)
    cls = SubprocVecEnv if vec == "subproc" else DummyVecEnv
    fns = [lambda i=i: make_metaworld_env(TASK, seed=20 + i) for i in range(n)]
    venv = PBRSVecEnvWrapper.from_env_fns(fns, n, model, PROMPT, vec_env_cls=cls)
    venv.reset()
    actions = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
    t = per_step(lambda: venv.step(actions), steps)
    venv.close()
    return t / n


def batched_gymnasium(model: RewardModel, n: int, steps: int, rng: np.random.Generator) -> float:
    from functools import partial

    from gymnasium.vector import AutoresetMode

    from rewarding_dino_gym.shaping.gym_vector import PBRSVectorWrapper

    fns = [partial(make_metaworld_env, TASK, seed=20 + i) for i in range(n)]
    envs = PBRSVectorWrapper.from_env_fns(fns, model, PROMPT, vectorization="async",
                                          autoreset_mode=AutoresetMode.SAME_STEP)
    envs.reset(seed=0)
    actions = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
    t = per_step(lambda: envs.step(actions), steps)
    envs.close()
    return t / n


def rows_for(size: int, depth: int, keep: float, args: argparse.Namespace) -> list[list[str]]:
    kwargs = {} if depth == FULL_DEPTH else {"depth": depth}
    cfg = RewardModelConfig(EncoderSpec(image_size=size, model_kwargs=kwargs),
                            render=RenderSpec(width=size, height=size, mesh_keep=keep))
    model = RewardModel.from_config(cfg, device=args.device, bf16=args.precision == "bf16")
    rng = np.random.default_rng(0)
    t_single, t_floor = single_and_floor(model, args.steps, rng)
    label = f"{size} px, {depth} blocks" + ("" if keep == 1.0 else f", mesh_keep {keep:g}")
    goal = "<= 0.55" if (size, depth, keep) == (64, 4, 1.0) else "report"
    rows = [[label, "PBRSRewardWrapper (1 env)", f"{1e3 * t_single:.1f}", f"{1e3 * t_floor:.1f} (floor)",
             f"{t_single / t_floor:.2f}", "<= 1.10"]]
    for vec in ("dummy", "subproc", "async"):
        for n in args.envs:
            t = batched(model, n, vec, max(3, args.steps // 2), rng)
            rows.append([label, f"{n} envs, {vec.capitalize()}VecEnv, batched", f"{1e3 * t:.1f}",
                         f"{1e3 * t_single:.1f} (single)", f"{t / t_single:.2f}", goal if n == 8 else ""])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", nargs="+", default=["224:12", "64:4", "64:4:0.2"], help="SIZE:DEPTH[:MESH_KEEP]")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--envs", type=int, nargs="+", default=[2, 4, 8])
    ap.add_argument("--precision", choices=PRECISIONS, default="auto",
                    help="the encoder's precision; auto: the library's rule (bf16 only where native)")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    args.precision = resolve_precision(args.precision, args.device)  # what the library itself would run here
    warnings.simplefilter("ignore")
    rows, per_env = [], {}
    for c in args.configs:
        size, depth, *keep = c.split(":")
        rows += rows_for(int(size), int(depth), float(keep[0]) if keep else 1.0, args)
    for label, _, ms, *_ in rows:
        per_env.setdefault(label, []).append(float(ms))
    for label, ms in per_env.items():  # simplified meshes vs the same config with full meshes, row by row
        base = label.split(", mesh_keep")[0]
        if base != label and base in per_env:
            for r, (t, t0) in zip([r for r in rows if r[0] == label], zip(ms, per_env[base])):
                r.append(f"{t / t0:.2f} of full meshes")
    print(f"# Shaping wrapper, 2 views, {args.precision}, {args.device} ({TASK}) — {machine()}\n")
    width = max(len(r) for r in rows)
    rows = [r + [""] * (width - len(r)) for r in rows]
    headers = ["config", "measure", "ms per env step", "reference (ms)", "ratio", "goal", "vs full meshes"]
    print(table(headers[:width], rows))


if __name__ == "__main__":
    main()

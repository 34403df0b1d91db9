"""Encoder throughput (images/s) at 224 px, fp32 vs bf16, and the head's share of a scoring call.

Runs the full ViT-S/16 DINOv3 architecture (surrogate weights: speed does not depend on the weights).
Usage: python benchmarks/bench_encoder.py [--size 224] [--batches 1 2 8] [--device cpu|cuda]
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
from common import best_time, machine, table

from rewarding_dino_gym.model.encoders import EncoderSpec, ImageEncoder
from rewarding_dino_gym.model.reward_model import RewardModel, RewardModelConfig
from rewarding_dino_gym.rendering.spec import RenderSpec


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", type=int, default=224)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 2, 8])
    ap.add_argument("--device", default="auto")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    enc = ImageEncoder(weights="random", image_size=args.size, device=args.device)
    rng = np.random.default_rng(0)
    rows = []
    for b in args.batches:
        imgs = rng.integers(0, 256, (b, args.size, args.size, 3), dtype=np.uint8)
        res = {}
        for bf16 in (False, True):
            enc.bf16 = bf16
            t = best_time(lambda: (enc.encode(imgs), sync(enc.device)), repeats=args.repeats)
            res[bf16] = t
        rows.append([b, f"{b / res[False]:.1f}", f"{b / res[True]:.1f}", f"{res[False] / res[True]:.2f}x",
                     f"{1e3 * res[False]:.0f}", f"{1e3 * res[True]:.0f}"])
    print(f"# Encoder throughput, ViT-S/16 DINOv3 arch at {args.size} px — {machine()}")
    print(table(["batch", "img/s fp32", "img/s bf16", "bf16 speed-up", "ms fp32", "ms bf16"], rows))

    # Head share: one scoring call = 1 encoder pass over N x 2 views + head.
    enc.bf16 = False
    cfg = RewardModelConfig(EncoderSpec(image_size=args.size), render=RenderSpec(width=args.size, height=args.size))
    model = RewardModel.from_config(cfg, image_encoder=enc)
    goal = torch.randn(384)
    share_rows = []
    for n in (1, 8):
        views = [rng.integers(0, 256, (n, args.size, args.size, 3), dtype=np.uint8) for _ in range(2)]
        tokens = model.encode_views(views)
        t_enc = best_time(lambda: (model.encode_views(views), sync(enc.device)), repeats=args.repeats)
        with torch.inference_mode():
            t_head = best_time(lambda: (model.head(tokens, goal), sync(enc.device)), repeats=args.repeats)
        share_rows.append([n, f"{1e3 * t_enc:.1f}", f"{1e3 * t_head:.2f}", f"{100 * t_head / (t_enc + t_head):.1f}%"])
    print(f"\n# Head share of a scoring call (N states x 2 views, fp32, {args.size} px)")
    print(table(["N", "encoder ms", "head ms", "head share"], share_rows))


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")

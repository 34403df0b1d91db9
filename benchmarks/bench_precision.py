"""bf16 autocast vs fp32 for the surrogate ViT-S/16 on this CPU, and the precision rule's choice, in one run.

Rows: images per second (2 threads) at 224 px (batch 16) and 64 px (batch 64), fp32 and bf16 autocast; what
``precision="auto"`` picks here; and the agreement of a head's scores from bf16 vs fp32 tokens (the shipped
default head, frames of a Meta-World rollout): max |score difference| / score spread, and the share of state
pairs whose order flips. Run it again under an emulated CPU without native bf16 to see the other side:

  python benchmarks/bench_precision.py
  ATEN_CPU_CAPABILITY=avx2 DNNL_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 python benchmarks/bench_precision.py
(AVX2-only: all three libraries that dispatch by CPU capped; DNNL_MAX_CPU_ISA=AVX512_CORE alone still uses AVX512)
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table  # noqa: E402

from rewarding_dino_gym.model.encoders import ImageEncoder  # noqa: E402
from rewarding_dino_gym.model.precision import ISA_CAPS, cpu_has_fast_bf16, resolve_precision  # noqa: E402


def images_per_s(enc: ImageEncoder, size: int, batch: int, repeats: int = 3) -> float:
    x = np.random.default_rng(0).integers(0, 255, (batch, size, size, 3), dtype=np.uint8)
    enc.encode(x)  # warm-up
    t = time.perf_counter()
    for _ in range(repeats):
        enc.encode(x)
    return batch * repeats / (time.perf_counter() - t)


def score_agreement() -> tuple[float, float]:
    from rewarding_dino_gym.hub.registry import default_head
    from rewarding_dino_gym.model.reward_model import RewardModel
    from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
    from rewarding_dino_gym.tasks.factory import make_metaworld_env

    model = RewardModel.from_pretrained(default_head())
    env = make_metaworld_env("drawer-open-v3", seed=0)
    env.reset(seed=0)
    renderer = MultiViewRenderer(model.config.render.nominal())
    frames = []
    for _ in range(64):
        env.step(env.action_space.sample())
        frames.append(renderer.render(env))
    views = [np.stack([f[v] for f in frames]) for v in range(len(model.config.render.cameras))]
    goal = model.goal_embedding("open the drawer")
    scores = {}
    for bf16 in (False, True):
        model.image_encoder.bf16 = bf16
        with torch.inference_mode():
            scores[bf16] = model.head(model.encode_views(views), goal).float().numpy()
    a, b = scores[False], scores[True]
    i, j = np.triu_indices(len(a), 1)
    flips = np.mean(np.sign(a[i] - a[j]) != np.sign(b[i] - b[j]))
    return float(np.abs(a - b).max() / np.ptp(a)), float(flips)


def main() -> None:
    warnings.simplefilter("ignore")
    torch.set_num_threads(2)
    rows = []
    for size, batch in ((224, 16), (64, 64)):
        speed = {}
        for bf16 in (False, True):
            enc = ImageEncoder(weights="random", image_size=size, bf16=bf16)
            speed[bf16] = images_per_s(enc, size, batch)
        rows.append([f"{size} px, batch {batch}", f"{speed[False]:.1f}", f"{speed[True]:.1f}",
                     f"{speed[True] / speed[False]:.2f}"])
    rel, flips = score_agreement()
    env = {k: os.environ.get(k, "-") for k in ISA_CAPS}
    print(f"# bf16 vs fp32, surrogate ViT-S/16 — {machine()}; {env}; torch CPU capability "
          f"{torch.backends.cpu.get_cpu_capability()}; native bf16 (probe): {cpu_has_fast_bf16()}; "
          f"precision auto -> {resolve_precision('auto', 'cpu')}\n")
    print(table(["images", "fp32 img/s", "bf16 img/s", "bf16 / fp32"], rows))
    print(f"\nshipped default head on 64 drawer-open frames: max |score(bf16 tokens) - score(fp32)| = {rel:.4f} of the "
          f"score spread; pair order flips: {flips:.4f}")


if __name__ == "__main__":
    main()

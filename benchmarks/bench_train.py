"""Training and embedding throughput.

1. Training pairs/s reading tokens from the memory-mapped feature cache vs the same loop on in-RAM arrays
   (goal: ratio >= 0.8).
2. Embedding images/s (rdino embed, incl. shard decompression and cache writes) vs a bare timm forward at the
   same batch size and precision (goal: ratio >= 0.85).

Usage: python benchmarks/bench_train.py --features DATASET/features [--steps 8]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table  # noqa: E402

from rewarding_dino_gym.dataset import Dataset  # noqa: E402
from rewarding_dino_gym.embed import EmbedConfig, FeatureCache, embed  # noqa: E402
from rewarding_dino_gym.train import TrainConfig, setup, train_epoch  # noqa: E402


def pairs_per_s(features: Path, in_ram: bool, steps: int, batch: int) -> float:
    import torch

    cfg = TrainConfig(features=features, out=Path(tempfile.mkdtemp()), epochs=1, pairs_per_epoch=steps * batch,
                      batch_size=batch, device="cpu", in_ram=in_ram)
    s = setup(cfg)
    opt = torch.optim.AdamW(s.model.head.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    train_epoch(s, TrainConfig(**{**cfg.__dict__, "pairs_per_epoch": batch}), opt, 99)  # warm-up
    t = time.perf_counter()
    train_epoch(s, cfg, opt, 1)
    return steps * batch / (time.perf_counter() - t)


def embed_vs_bare(features: Path, batch: int, n_images: int) -> tuple[float, float]:
    from rewarding_dino_gym.encoders import ImageEncoder

    meta = FeatureCache(features).meta
    ds = Dataset(meta["dataset"])
    enc = ImageEncoder(weights="random", image_size=ds.render.width, bf16=True)
    imgs = ds.load_images(0, ds.cameras[0])[:batch]
    x = enc.preprocess(imgs)
    import torch

    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
        enc.model.forward_features(x)
        t = time.perf_counter()
        reps = max(1, n_images // batch)
        for _ in range(reps):
            enc.model.forward_features(x)
        bare = reps * batch / (time.perf_counter() - t)
    # two shards' worth of real embedding, through the library (decompression, float16 conversion, memmap writes)
    out = Path(tempfile.mkdtemp())
    sub = Path(tempfile.mkdtemp())
    shutil.copy(ds.root / "dataset.json", sub)
    for shard in ds.shards[:2]:
        (sub / "shards" / shard.task).mkdir(parents=True, exist_ok=True)
        shutil.copy(shard.path, sub / "shards" / shard.task / shard.path.name)
    cfg = EmbedConfig(dataset=sub, out=out, encoder_weights="random", cameras=(ds.cameras[0],), batch_size=batch)
    n = Dataset(sub).num_frames
    _ = enc.fingerprint  # a one-off hash of the weights per encoder, not a per-image cost
    t = time.perf_counter()
    embed(cfg, encoder=enc, progress=False)
    lib = n / (time.perf_counter() - t)
    shutil.rmtree(out)
    shutil.rmtree(sub)
    return lib, bare


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--features", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--embed-batch", type=int, default=16)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    mm = pairs_per_s(args.features, False, args.steps, args.batch)
    ram = pairs_per_s(args.features, True, args.steps, args.batch)
    lib, bare = embed_vs_bare(args.features, args.embed_batch, 96)
    print(f"# Training / embedding throughput — {machine()}\n")
    print(table(["measure", "value", "reference", "ratio", "goal"], [
        [f"train pairs/s, memmap cache (batch {args.batch})", f"{mm:.0f}", f"{ram:.0f} (in RAM)", f"{mm / ram:.2f}",
         ">= 0.8"],
        [f"embed img/s, rdino embed (batch {args.embed_batch}, bf16)", f"{lib:.1f}", f"{bare:.1f} (bare timm)",
         f"{lib / bare:.2f}", ">= 0.85"],
    ]))


if __name__ == "__main__":
    main()

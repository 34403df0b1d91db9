"""Training and embedding throughput, every row measured in this one run.

1. Head training pairs/s of ``rdino train``'s loop (``train_epoch``: pair sampling, prefetching, gathering, the
   head under autocast, RankNet loss, AdamW) with the cache resident and memory-mapped, against
   * the *floor*: the same math in its fastest form (tokens already resident in 16 bits, one ``index_select``
     per batch, the head, the loss and AdamW; no sampler, no thread), goal >= 0.85 of it;
   * the *previous loop* (before 0.2): numpy gather, a float32 copy of every batch, one ``Conv1d`` per view over
     transposed tokens, no CPU autocast; goal >= 3x.
2. Embedding images/s (rdino embed, incl. shard decompression and cache writes) vs a bare timm forward at the same
   batch size and precision (goal: ratio >= 0.85).

Usage: python benchmarks/bench_train.py --features DATASET/features [--steps 6] [--batch 512] [--device cuda]
(the token count per view, hence 224 or 512 px, is the cache's).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table  # noqa: E402

from rewarding_dino_gym.collect.dataset import Dataset  # noqa: E402
from rewarding_dino_gym.features.embed import EmbedConfig, FeatureCache, embed  # noqa: E402
from rewarding_dino_gym.model.precision import resolve_precision  # noqa: E402
from rewarding_dino_gym.training.loop import TrainConfig, setup, train_epoch  # noqa: E402


def loop_pairs_per_s(features: Path, storage: str, steps: int, batch: int, device: str) -> tuple[float, object]:
    import torch

    cfg = TrainConfig(features=features, out=Path(tempfile.mkdtemp()), epochs=1, pairs_per_epoch=steps * batch,
                      batch_size=batch, device=device, token_storage=storage)
    s = setup(cfg)
    opt = torch.optim.AdamW(s.model.head.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    train_epoch(s, TrainConfig(**{**cfg.__dict__, "pairs_per_epoch": batch}), opt, 99)  # warm-up
    _sync(s.device)
    t = time.perf_counter()
    train_epoch(s, cfg, opt, 1)
    _sync(s.device)
    return steps * batch / (time.perf_counter() - t), s


def _sync(device: object) -> None:
    import torch

    if getattr(device, "type", "cpu") == "cuda":
        torch.cuda.synchronize()


def floor_pairs_per_s(s: object, steps: int, batch: int) -> float:
    """The head's math alone on resident 16-bit tokens: the fastest form of one training step found."""
    import torch

    from rewarding_dino_gym.training.losses import pairwise_logistic_loss

    head, res = s.model.head, s.batcher.resident
    opt = torch.optim.AdamW(head.parameters(), lr=3e-4, weight_decay=0.03)
    n_rows = s.batcher.rows
    rng = np.random.default_rng(0)
    goal_index = torch.zeros(2 * batch, dtype=torch.long, device=s.device)  # FiLM once per distinct goal, as rdino
    idx = [torch.from_numpy(rng.integers(0, n_rows, 4 * batch)).to(s.device) for _ in range(steps + 1)]
    buf = torch.empty((4 * batch, *res.shape[1:]), dtype=res.dtype, device=s.device)  # reused: no page faults

    def step(i: int) -> None:
        tokens = torch.index_select(res, 0, idx[i], out=buf).view(2 * batch, 2, *res.shape[1:])
        with torch.autocast(s.device.type, dtype=torch.bfloat16, enabled=s.dtype == torch.bfloat16):
            out = head(tokens, s.goals, goal_index=goal_index).float()
        loss = pairwise_logistic_loss(out[:batch] - out[batch:], out.new_ones(batch), 2.0)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    head.train()
    step(steps)
    _sync(s.device)
    t = time.perf_counter()
    for i in range(steps):
        step(i)
    _sync(s.device)
    return steps * batch / (time.perf_counter() - t)


def previous_loop_pairs_per_s(s: object, steps: int, batch: int) -> float:
    """The loop as it was before 0.2, rebuilt here: numpy fp16 gather -> float32 batch -> Conv1d per view (fp32)."""
    import torch

    from rewarding_dino_gym.model.head import RewardHead, conv1d_reference_forward
    from rewarding_dino_gym.training.losses import pairwise_logistic_loss

    head = RewardHead(s.model.head.config).to(s.device)
    opt = torch.optim.AdamW(head.parameters(), lr=3e-4, weight_decay=0.03)
    cams = s.batcher.cameras
    mm = {c: s.batcher.cache.tokens[c] for c in cams}
    rng = np.random.default_rng(0)
    goal = s.goals[torch.zeros(2 * batch, dtype=torch.long, device=s.device)]

    def forward(tokens: torch.Tensor) -> torch.Tensor:
        return conv1d_reference_forward(head, tokens, goal)

    def take(cam: str, rows: np.ndarray) -> np.ndarray:
        order = np.argsort(rows, kind="stable")
        out = np.empty((len(rows), *mm[cam].shape[1:]), np.float16)
        out[order] = mm[cam][rows[order]]
        return out

    def step() -> None:
        rows = rng.integers(0, s.batcher.rows, 2 * batch)
        tokens = torch.from_numpy(np.stack([take(cams[0], rows), take(cams[1], rows)], axis=1)).float()
        out = forward(tokens.to(s.device))
        loss = pairwise_logistic_loss(out[:batch] - out[batch:], out.new_ones(batch), 2.0)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    step()
    _sync(s.device)
    t = time.perf_counter()
    for _ in range(steps):
        step()
    _sync(s.device)
    return steps * batch / (time.perf_counter() - t)


def embed_vs_bare(features: Path, batch: int, n_images: int) -> tuple[float, float, str]:
    """(rdino embed img/s, bare timm img/s, the precision both ran in: ``rdino embed``'s ``auto`` on this CPU)."""
    import torch

    from rewarding_dino_gym.model.encoders import ImageEncoder

    meta = FeatureCache(features).meta
    ds = Dataset(meta["dataset"])
    precision = resolve_precision("auto", "cpu")  # the same for both sides, or the ratio compares precisions
    enc = ImageEncoder(weights="random", image_size=ds.render.width, bf16=precision == "bf16")
    imgs = ds.load_images(0, ds.cameras[0])[:batch]
    x = enc.preprocess(imgs)
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
        enc.model.forward_features(x)
        t = time.perf_counter()
        reps = max(1, n_images // batch)
        for _ in range(reps):
            enc.model.forward_features(x)
        bare = reps * batch / (time.perf_counter() - t)
    # two shards' worth of real embedding, through the library (decompression, float16 conversion, memmap writes)
    out, sub = Path(tempfile.mkdtemp()), Path(tempfile.mkdtemp())
    shutil.copy(ds.root / "dataset.json", sub)
    for shard in ds.shards[:2]:
        (sub / "shards" / shard.task).mkdir(parents=True, exist_ok=True)
        shutil.copy(shard.path, sub / "shards" / shard.task / shard.path.name)
    cfg = EmbedConfig(dataset=sub, out=out, encoder_weights="random", cameras=(ds.cameras[0],), batch_size=batch,
                      precision=precision)
    n = Dataset(sub).num_frames
    _ = enc.fingerprint  # a one-off hash of the weights per encoder, not a per-image cost
    t = time.perf_counter()
    embed(cfg, encoder=enc, progress=False)
    lib = n / (time.perf_counter() - t)
    shutil.rmtree(out)
    shutil.rmtree(sub)
    return lib, bare, precision


def training_rows(features: Path, steps: int, batch: int, device: str) -> list[list[object]]:
    res, s = loop_pairs_per_s(features, "resident", steps, batch, device)
    mm, _ = loop_pairs_per_s(features, "memmap", steps, batch, device)
    floor = floor_pairs_per_s(s, steps, batch)
    prev = previous_loop_pairs_per_s(s, steps, batch)
    dtype = str(s.dtype).replace("torch.", "")
    tokens = s.batcher.token_shape[0]
    tag = f"batch {batch}, {tokens} tokens/view, {dtype}"
    return [
        [f"rdino train loop, resident ({tag})", f"{res:.0f}", f"{floor:.0f} (floor)", f"{res / floor:.2f}", ">= 0.85"],
        [f"rdino train loop, memmap ({tag})", f"{mm:.0f}", f"{floor:.0f} (floor)", f"{mm / floor:.2f}", "-"],
        ["rdino train loop vs the previous loop", f"{res:.0f}", f"{prev:.0f} (previous, fp32 Conv1d)",
         f"{res / prev:.2f}x", ">= 3x"],
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--features", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--embed-batch", type=int, default=16)
    ap.add_argument("--device", default="auto")
    ap.add_argument("--no-embed", action="store_true", help="training rows only")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    rows = training_rows(args.features, args.steps, args.batch, args.device)
    if not args.no_embed:
        lib, bare, precision = embed_vs_bare(args.features, args.embed_batch, 96)
        rows.append([f"embed img/s, rdino embed (batch {args.embed_batch}, {precision})", f"{lib:.1f}",
                     f"{bare:.1f} (bare timm)", f"{lib / bare:.2f}", ">= 0.85"])
    print(f"# Training / embedding throughput — {machine()}\n")
    print(table(["measure", "pairs/s or img/s", "reference", "ratio", "goal"], rows))


if __name__ == "__main__":
    main()

"""PCA-compressed feature caches: size per image and head quality for k in {16, 32, 64, full}, in one run.

Every k trains the same recipe on the same cache (PCA-compressed with ``rdino compress``, then ``rdino train``,
whose checkpoints fold the projection back into a full-token head) and is evaluated by ``rdino evaluate`` on the
same evaluation set, like any other model. Also the paper-scale size table: the measured bytes per image times
the paper's 809,886 images, at 224 and 512 px.

Surrogate encoder: random-init ViT tokens may compress differently from DINOv3's; re-measure on real features.

Usage: python benchmarks/bench_compress.py TRAIN_FEATURES EVAL_DATASET [--ks 16 32 64 0] [--epochs 8]
       [--preset cpu-small] [--out runs/bench_compress]     (k = 0: the full cache)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table  # noqa: E402

from rewarding_dino_gym.evaluation.evaluate import EvalConfig, evaluate  # noqa: E402
from rewarding_dino_gym.features.compress import CompressConfig, compress  # noqa: E402
from rewarding_dino_gym.features.embed import FeatureCache  # noqa: E402
from rewarding_dino_gym.training.loop import TrainConfig, preset, train  # noqa: E402

PAPER_IMAGES = 809_886
TOKENS = {224: 196, 512: 1024}


def bytes_per_image(cache: FeatureCache) -> float:
    files = [cache.root / f"tokens_{c}.npy" for c in cache.cameras]
    return sum(f.stat().st_size for f in files) / (len(cache.rows) * len(files))


def run_k(k: int, args: argparse.Namespace) -> dict:
    out = args.out / (f"k{k}" if k else "full")
    result_path = out / "result.json"
    if result_path.is_file():
        return json.loads(result_path.read_text())
    t0 = time.perf_counter()
    cache = (compress(CompressConfig(features=args.features, k=k, out=out / "features")) if k
             else FeatureCache(args.features))
    t_compress = time.perf_counter() - t0
    p = preset(args.preset)
    res = train(TrainConfig(features=cache.root, out=out / "run", epochs=args.epochs,
                            pairs_per_epoch=p.pairs_per_epoch, batch_size=p.batch_size, lr=p.lr,
                            lr_schedule=p.lr_schedule, preset=args.preset))  # the dataset's training tasks
    rep = evaluate(EvalConfig(model=out / "run" / "best", dataset=args.eval_dataset, out=out / "report"))
    o = rep["overall"]
    result = {"k": k, "bytes_per_image": bytes_per_image(cache), "compress_s": t_compress,
              "explained": cache.meta.get("compression", {}).get("explained_variance"),
              "val_accuracy": res.best_val_accuracy, "eval_accuracy": o["accuracy"],
              "best_baseline": max(o["baselines"].values()), "tau_random": o["tau_mean"]["random"],
              "tau_expert": o["tau_mean"]["expert"],
              "pairs_per_s": sum(h["pairs_per_s"] for h in res.history) / len(res.history)}
    result_path.write_text(json.dumps(result, indent=1) + "\n")
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("features", type=Path)
    ap.add_argument("eval_dataset", type=Path)
    ap.add_argument("--ks", type=int, nargs="+", default=[16, 32, 64, 0])
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--preset", default="cpu-small", help="whose recipe (lr, schedule, pairs per epoch) to train with")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_compress"))
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    results = [run_k(k, args) for k in args.ks]
    full_dim = int(FeatureCache(args.features).meta["dim"])
    print(f"# PCA-compressed caches (SURROGATE encoder, {args.features}; {args.epochs} epochs of the {args.preset} "
          f"recipe per k) — {machine()}\n")
    print(table(["k", "bytes/image", "explained variance (slots)", "val acc", "eval acc", "best baseline",
                 "tau random", "tau expert", "train pairs/s"],
                [[r["k"] or f"full ({full_dim})", f"{r['bytes_per_image']:,.0f}",
                  ", ".join(f"{e:.3f}" for e in r["explained"]) if r["explained"] else "1",
                  f"{r['val_accuracy']:.3f}", f"{r['eval_accuracy']:.3f}", f"{r['best_baseline']:.3f}",
                  f"{r['tau_random']:.3f}", f"{r['tau_expert']:.3f}", f"{r['pairs_per_s']:.0f}"] for r in results]))
    print(f"\n# Paper-scale cache ({PAPER_IMAGES:,} images, float16; bytes = images x tokens x k x 2)\n")
    rows = []
    for size, tokens in TOKENS.items():
        for r in results:
            k = r["k"] or full_dim
            rows.append([f"{size} px ({tokens} tokens)", r["k"] or f"full ({full_dim})",
                         f"{PAPER_IMAGES * tokens * k * 2 / 1e9:,.1f} GB"])
    print(table(["resolution", "k", "cache size"], rows))


if __name__ == "__main__":
    main()

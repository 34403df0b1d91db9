"""The CPU-RL configuration's trade-off: head quality at 64 px with a 4-block surrogate vs 64 px full depth vs 224 px.

Each row is the whole ``cpu-rl`` pipeline (``rdino quickstart --preset cpu-rl``: window-close-v3, 2 cameras,
16 + 16 episodes of 150 steps, 16 epochs of 32k pairs, evaluation set of another seed) with only the resolution
and the encoder depth changed; collection seeds are equal, so every row sees the same states rendered at its size.
Surrogate encoder (random-init ViT-S/16): these numbers compare configurations, not DINOv3 features.
The per-env-step cost of each configuration is ``benchmarks/bench_wrapper.py``'s.

A third field renders with simplified meshes (``64:4:0.2``: ``RenderSpec.mesh_keep``), training and evaluation
data alike, so a row against its full-mesh twin shows what the cheaper renders cost in head quality.

Usage: python benchmarks/bench_rl_config.py [--out runs/bench_rl_config] [--configs 64:4 64:12 224:12 64:4:0.2]
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table  # noqa: E402

from rewarding_dino_gym.cli.quickstart import run_quickstart  # noqa: E402
from rewarding_dino_gym.training.presets import Preset, preset  # noqa: E402

FULL_DEPTH = 12


def config(size: int, depth: int, mesh_keep: float = 1.0) -> Preset:
    base = preset("cpu-rl")
    kwargs = {} if depth == FULL_DEPTH else {"depth": depth}
    return Preset(**{**asdict(base), "image_size": size, "encoder_kwargs": kwargs, "mesh_keep": mesh_keep,
                     "note": f"cpu-rl at {size} px, {depth} blocks, meshes at {mesh_keep:g}"})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/bench_rl_config"))
    ap.add_argument("--configs", nargs="+", default=["64:4", "64:12", "224:12", "64:4:0.2"],
                    help="SIZE:DEPTH[:MESH_KEEP]")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    rows = []
    for c in args.configs:
        size, depth, *keep = c.split(":")
        size, depth, mesh_keep = int(size), int(depth), float(keep[0]) if keep else 1.0
        out = args.out / (f"{size}px_d{depth}" + ("" if mesh_keep == 1.0 else f"_mesh{mesh_keep:g}"))
        if not (out / "quickstart.json").is_file():
            run_quickstart(out, "cpu-rl", custom=config(size, depth, mesh_keep))
        q = json.loads((out / "quickstart.json").read_text())
        b = q["eval_baselines"]
        label = f"{size} px, {depth} blocks" + ("" if mesh_keep == 1.0 else f", meshes {mesh_keep:g}")
        rows.append([label, f"{q['best_val_accuracy']:.3f}", f"{q['eval_accuracy']:.3f}",
                     f"{max(b.values()):.3f}", f"{q['eval_tau_random']:.3f}", f"{q['eval_tau_expert']:.3f}",
                     f"{q['seconds'] / 60:.1f}", "yes" if q["beats_baselines"] else "no"])
    print(f"# CPU-RL configuration: head quality per resolution and depth (SURROGATE encoder) — {machine()}\n")
    print(table(["config", "val acc", "eval acc", "best baseline", "tau random", "tau expert", "pipeline min",
                 "beats baselines"], rows))


if __name__ == "__main__":
    main()

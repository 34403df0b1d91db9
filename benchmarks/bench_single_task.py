"""Single-task reward quality (surrogate encoder unless DINOv3 weights are given): collect -> embed -> train ->
evaluate on one Meta-World task, with a separately seeded test set.

Goal (issue 11, surrogate): test pairwise accuracy >= 0.95 and random-trajectory Kendall tau >= 0.4. Every stage
resumes or skips when complete, so a re-run only re-prints the table.

Usage: python benchmarks/bench_single_task.py [--task drawer-open-v3] [--out runs/single] [--episodes 16]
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

from rewarding_dino_gym.collect.collector import CollectConfig, collect  # noqa: E402
from rewarding_dino_gym.evaluation.evaluate import EvalConfig, evaluate  # noqa: E402
from rewarding_dino_gym.features.embed import EmbedConfig, embed  # noqa: E402
from rewarding_dino_gym.rendering.renderer import GRIPPER_CAMERA, RenderSpec  # noqa: E402
from rewarding_dino_gym.training.loop import TrainConfig, train  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="drawer-open-v3")
    ap.add_argument("--out", type=Path, default=Path("runs/single"))
    ap.add_argument("--episodes", type=int, default=16, help="random and expert training episodes each")
    ap.add_argument("--test-episodes", type=int, default=4)
    ap.add_argument("--max-steps", type=int, default=150)
    ap.add_argument("--epochs", type=int, default=16)
    ap.add_argument("--pairs-per-epoch", type=int, default=32768)
    ap.add_argument("--lr", type=float, default=1e-3, help="cpu-small's; the paper's is 3e-4")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    spec = RenderSpec(cameras=(GRIPPER_CAMERA, "corner"), width=224, height=224, jitter_pos=0.01, jitter_rot_deg=3.0)
    times: dict[str, float] = {}

    def stage(name: str, fn: object) -> object:
        t = time.perf_counter()
        out = fn()  # type: ignore[operator]
        times[name] = time.perf_counter() - t
        return out

    train_ds, test_ds = args.out / "train", args.out / "test"
    stage("collect", lambda: collect(CollectConfig(
        out=train_ds, tasks=[args.task], random_episodes=args.episodes, expert_episodes=args.episodes,
        max_steps=args.max_steps, render=spec, seed=0, workers=args.workers)))
    stage("collect test", lambda: collect(CollectConfig(
        out=test_ds, tasks=[args.task], random_episodes=args.test_episodes, expert_episodes=args.test_episodes,
        max_steps=args.max_steps, render=spec, seed=1, workers=args.workers)))
    cache = stage("embed", lambda: embed(EmbedConfig(dataset=train_ds, kept_only=True), progress=False))
    result = stage("train", lambda: train(TrainConfig(
        features=cache.root, out=args.out / "run", epochs=args.epochs, pairs_per_epoch=args.pairs_per_epoch,
        lr=args.lr, lr_schedule="cosine", tasks=(args.task,)), progress=False))
    report = stage("evaluate", lambda: evaluate(EvalConfig(model=args.out / "run" / "best", dataset=test_ds,
                                                          out=args.out / "report"), progress=False))
    o = report["overall"]
    surrogate = " (SURROGATE encoder: random-init, not DINOv3)" if report["encoder"]["surrogate"] else ""
    print(f"# Single-task reward quality: {args.task}{surrogate} — {machine()}\n")
    print(table(["measure", "value", "goal"], [
        ["validation accuracy (held-out training trajectories)", f"{result.best_val_accuracy:.3f}", "-"],
        ["test pairwise accuracy (seed 1)", f"{o['accuracy']:.3f}", ">= 0.95"],
        ["best trivial baseline on the same pairs", f"{max(o['baselines'].values()):.3f}", "-"],
        ["Kendall tau, random trajectories", f"{o['tau_mean']['random']:.3f}", ">= 0.4"],
        ["Kendall tau, expert trajectories", f"{o['tau_mean']['expert']:.3f}", "-"],
        ["training pairs", f"{args.epochs * args.pairs_per_epoch}", "-"],
        *[[f"minutes: {k}", f"{v / 60:.1f}", "-"] for k, v in times.items()],
    ]))
    (args.out / "bench_single_task.json").write_text(json.dumps(
        {"task": args.task, "accuracy": o["accuracy"], "tau": o["tau_mean"], "baselines": o["baselines"],
         "val_accuracy": result.best_val_accuracy, "seconds": times}, indent=1) + "\n")


if __name__ == "__main__":
    main()

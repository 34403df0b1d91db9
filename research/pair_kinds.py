"""Where does a head lose to the trivial policy-then-step baseline? Pair accuracy by kind of pair, per task.

``rdino evaluate`` compares a head with trivial baselines that read the data's bookkeeping (policy kind: expert
frames above random ones; step index; policy then step). Its pairs (|dr| >= 0.01, sampled as evaluate samples them)
are of five kinds: both frames from one expert episode, from two expert episodes, from one random episode, from two
random episodes, and one expert with one random frame. This script splits the head's and the baseline's accuracy by
kind and by |dr|, on the evaluation set and on the training set (the head saw those frames: a gap between the two
is overfitting to the training layouts, not a ranking the head cannot express).

  python -m research.pair_kinds weights/rdino-surrogate-v2-s16d4-64m02-24task \
      --eval runs/cpu-rl-24task/data/eval --train runs/cpu-rl-24task/data/train \
      --train-features runs/cpu-rl-24task/data/train/features \
      --tasks door-lock-v3 handle-press-side-v3 window-close-v3 \
      --out research/results/rl-grid/head-candidates/pair_kinds
  # the committed table again, from its JSON alone
  python -m research.pair_kinds --from-json research/results/rl-grid/head-candidates/pair_kinds.json \
      --out research/results/rl-grid/head-candidates/pair_kinds
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.evaluation.evaluate import EvalConfig, baseline_scores, ensure_features, score_rows
from rewarding_dino_gym.evaluation.metrics import pairwise_accuracy, sample_pairs
from rewarding_dino_gym.model.reward_model import RewardModel

KINDS = ("expert, same episode", "expert, two episodes", "random, same episode", "random, two episodes",
         "expert vs random")
DR_BINS = ((0.01, 0.05), (0.05, 0.2), (0.2, np.inf))


def pair_kind(ix: dict[str, np.ndarray], a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Index into KINDS of each pair of dataset rows (a[i], b[i])."""
    ea, eb = ix["policy"][a] == 1, ix["policy"][b] == 1
    same = ix["traj"][a] == ix["traj"][b]
    kind = np.full(len(a), 4)
    kind[ea & eb] = np.where(same[ea & eb], 0, 1)
    kind[~ea & ~eb] = np.where(same[~ea & ~eb], 2, 3)
    return kind


def _acc(s: np.ndarray, r: np.ndarray, a: np.ndarray, b: np.ndarray, m: np.ndarray) -> float | None:
    # evaluate's own measure (a tied score counts half), so the "all" row is the report's accuracy
    return pairwise_accuracy(s[a[m]], s[b[m]], r[a[m]], r[b[m]]) if m.any() else None


def task_pair_kinds(model: RewardModel, cache: Any, ds: Dataset, task: str, pairs: int,
                    rng: np.random.Generator) -> dict[str, Any]:
    """The head's and policy-then-step's accuracy on ``task``'s pairs, overall, by kind and by |dr| bin."""
    ix = ds.index
    rows = ds.task_rows(task)
    rows = rows[np.isin(rows, cache.rows)]
    if not len(rows):
        raise ValueError(f"{task!r} has no frames in both {ds.root} and its feature cache; pass one of {ds.tasks}")
    r = ix["reward_norm"][rows]
    a, b = sample_pairs(np.zeros(len(rows)), r, pairs, rng, oriented=True)
    prompt = ds.task_spec(task).prompts[0]
    second = model.config.render.cameras[1]
    head = score_rows(model, cache, rows, second, [prompt])[prompt]
    base = baseline_scores(ix, rows)["policy_then_step"]
    kind, dr = pair_kind(ix, rows[a], rows[b]), r[a] - r[b]
    groups = {"all": np.ones(len(a), bool), **{k: kind == i for i, k in enumerate(KINDS)},
              **{f"|dr| in [{lo}, {hi})": (dr >= lo) & (dr < hi) for lo, hi in DR_BINS}}
    return {"task": task, "frames": int(len(rows)), "camera": second, "prompt": prompt,
            "groups": {g: {"pairs": int(m.sum()), "head": _acc(head, r, a, b, m),
                           "policy_then_step": _acc(base, r, a, b, m)}
                       for g, m in groups.items()}}


def markdown(results: dict[str, list[dict[str, Any]]]) -> str:
    lines = ["| split | task | pairs | head | policy then step |", "|---|---|---|---|---|"]
    for split, tasks in results.items():
        for t in tasks:
            for g, v in t["groups"].items():
                if v["pairs"]:
                    lines.append(f"| {split} | {t['task']}: {g} | {v['pairs']} | {v['head']:.3f} | "
                                 f"{v['policy_then_step']:.3f} |")
    return "\n".join(lines) + "\n"


def feature_splits(model: RewardModel, splits: dict[str, tuple[Path, Path | None]]
                   ) -> Iterator[tuple[str, Dataset, Any]]:
    """Per split name: ``(name, dataset, feature cache)``, the cache found (or embedded) as ``rdino evaluate`` does
    (it reads only features and precision from the config)."""
    for split, (root, features) in splits.items():
        ds = Dataset(root)
        yield split, ds, ensure_features(EvalConfig(model=".", dataset=root, out=".", features=features), model, ds)


def run(model: RewardModel, splits: dict[str, tuple[Path, Path | None]], tasks: list[str], pairs: int = 20000,
        seed: int = 0) -> dict[str, list[dict[str, Any]]]:
    """Per split name: (dataset, feature cache or None for the model's default next to the dataset)."""
    out = {}
    for split, ds, cache in feature_splits(model, splits):
        rng = np.random.default_rng(seed)
        out[split] = [task_pair_kinds(model, cache, ds, t, pairs, rng) for t in tasks]
    return out


def add_split_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of a probe that scores a head's pairs on an evaluation and a training split (this one's and
    :mod:`research.prompt_swap`'s); :func:`splits_of` reads them."""
    p.add_argument("model", nargs="?", help="a head directory (config.json + model.safetensors)")
    p.add_argument("--eval", help="evaluation dataset")
    p.add_argument("--eval-features", help="its feature cache (default: features_<fingerprint> inside it)")
    p.add_argument("--train", help="training dataset, to see the same split on frames the head was trained on")
    p.add_argument("--train-features", help="its feature cache")
    p.add_argument("--pairs", type=int, default=20000, help="pairs per task, as rdino evaluate's pairs_per_task")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--from-json", type=Path, help="only rewrite <out>.md from an earlier run's <out>.json (the "
                   "committed tables regenerate without the datasets)")
    p.add_argument("--out", required=True, help="output stem: writes <out>.json and <out>.md")


def splits_of(args: argparse.Namespace) -> dict[str, tuple[Path, Path | None]]:
    splits = {"eval": (Path(args.eval), args.eval_features and Path(args.eval_features))}
    if args.train:
        splits["train"] = (Path(args.train), args.train_features and Path(args.train_features))
    return splits


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_split_arguments(p)
    p.add_argument("--tasks", nargs="+")
    args = p.parse_args(argv)
    out = Path(args.out)
    if args.from_json:
        results = json.loads(args.from_json.read_text())["results"]
    else:
        if not (args.model and args.eval and args.tasks):
            p.error("pass MODEL --eval DATASET --tasks TASK ... (or --from-json an earlier <out>.json)")
        results = measure(args, out)
    out.with_suffix(".md").write_text(markdown(results))
    print(markdown(results))


def measure(args: argparse.Namespace, out: Path) -> dict[str, list[dict[str, Any]]]:
    """Split the head's pairs by kind on the datasets ``args`` names; writes ``<out>.json``."""
    splits = splits_of(args)
    results = run(RewardModel.from_pretrained(args.model), splits, args.tasks, args.pairs, args.seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"about": __doc__.split("\n\n")[0], "model": Path(args.model).name,
            "datasets": {k: Path(v[0]).name for k, v in splits.items()}, "pairs_per_task": args.pairs,
            "seed": args.seed, "results": results}
    out.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    return results


if __name__ == "__main__":
    main()

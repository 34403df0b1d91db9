"""Does a head read the goal? One task's pairs scored under its own prompts and under another task's.

Two tasks that share a scene and differ only in which way a part should move (door-lock and door-unlock: the same
door, the lever down or up) give the same frames opposite rewards, and their prompts are near neighbours in the
text encoder's space ("turn the door lock" / "turn the door lock open"). A head can only rank both if its FiLM
tells the prompts apart. This script scores ``--task``'s pairs (sampled as ``rdino evaluate`` samples them) with
each of its training prompts and each of ``--other``'s, on the evaluation and the training set, and reports:

- the accuracy under each prompt (under the other task's prompts a head that reads the goal should fall *below*
  0.5 on pairs the two tasks order oppositely);
- the Spearman correlation between the two tasks' mean scores over the same frames (near 1: the head scores the
  frames the same whichever goal it is given);
- the cosine similarity of the prompts' goal embeddings, and of the FiLM scale/shift they produce.

  python -m research.prompt_swap research/results/rl-grid-s345/head-candidate-v4/uniform/model \\
      --eval runs/head-v4/data/eval --train runs/head-v4/data/train \\
      --train-features runs/head-v4/data/train/features \\
      --task door-lock-v3 --other door-unlock-v3 \\
      --out research/results/rl-grid-s345/head-candidate-v4/prompt_swap
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.stats import spearmanr

from research.pair_kinds import add_split_arguments, feature_splits, splits_of
from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.evaluation.evaluate import score_rows
from rewarding_dino_gym.evaluation.metrics import pairwise_accuracy, sample_pairs
from rewarding_dino_gym.model.reward_model import RewardModel
from rewarding_dino_gym.tasks.catalogue import task_info


def _cos(x: np.ndarray) -> np.ndarray:
    # a zero vector (an untrained FiLM generator) has no direction: its similarities are NaN, not a warning
    norm = np.linalg.norm(x, axis=1, keepdims=True)
    x = np.divide(x, norm, out=np.full_like(x, np.nan), where=norm > 0)
    return x @ x.T


def film_vectors(model: RewardModel, prompts: list[str]) -> np.ndarray:
    """Per prompt, the FiLM generator's raw output (gamma - 1 and beta of every modulated layer): how the head
    departs from its unconditioned self for this goal (gamma itself would be dominated by its constant 1)."""
    goals = torch.stack([model.goal_embedding(p) for p in prompts])
    with torch.inference_mode():
        return model.head.film.net(goals.to(model.head.film.net[0].weight.dtype)).float().cpu().numpy()


def embedding_similarity(model: RewardModel, own: list[str], other: list[str]) -> dict[str, float]:
    """Mean cosine similarity of the goal embeddings and of the FiLM outputs: within a task, across the two."""
    n = len(own)
    out = {}
    for name, vec in (("goal_embedding", torch.stack([model.goal_embedding(p) for p in own + other]).cpu().numpy()),
                      ("film", film_vectors(model, own + other))):
        c = _cos(vec.astype(np.float64))
        within = np.concatenate([c[:n, :n][np.triu_indices(n, 1)], c[n:, n:][np.triu_indices(len(other), 1)]])
        out[f"{name}_within_task"] = float(within.mean())
        out[f"{name}_across_tasks"] = float(c[:n, n:].mean())
    return out


def split_result(model: RewardModel, cache: Any, ds: Dataset, task: str, other: str, pairs: int,
                 rng: np.random.Generator) -> dict[str, Any]:
    """Accuracy of ``task``'s pairs under each prompt of both tasks, and how alike the two tasks' scores are."""
    rows = ds.task_rows(task)
    rows = rows[np.isin(rows, cache.rows)]
    if not len(rows):
        raise ValueError(f"{task!r} has no frames in both {ds.root} and its feature cache; pass one of {ds.tasks}")
    r = ds.index["reward_norm"][rows]
    a, b = sample_pairs(np.zeros(len(rows)), r, pairs, rng, oriented=True)
    second = model.config.render.cameras[1]
    own, oth = task_info(task).prompts, task_info(other).prompts
    scores = score_rows(model, cache, rows, second, own + oth)
    big = (r[a] - r[b]) >= 0.7

    def acc(s: np.ndarray, m: np.ndarray) -> float:
        return pairwise_accuracy(s[a[m]], s[b[m]], r[a[m]], r[b[m]])

    every = np.ones(len(a), bool)
    mean_own, mean_oth = np.mean([scores[p] for p in own], 0), np.mean([scores[p] for p in oth], 0)
    return {"frames": int(len(rows)), "pairs": int(len(a)), "pairs_dr_ge_0.7": int(big.sum()),
            "accuracy": {p: {"all": acc(scores[p], every), "dr_ge_0.7": acc(scores[p], big) if big.any() else None,
                             "prompt_of": task if p in own else other} for p in own + oth},
            "spearman_own_vs_other": float(spearmanr(mean_own, mean_oth).statistic)}


def run(model: RewardModel, splits: dict[str, tuple[Path, Path | None]], task: str, other: str,
        pairs: int = 20000, seed: int = 0) -> dict[str, Any]:
    """Per split name: (dataset, feature cache or None for the model's default next to the dataset)."""
    out: dict[str, Any] = {"similarity": embedding_similarity(model, task_info(task).prompts,
                                                              task_info(other).prompts), "splits": {}}
    for split, ds, cache in feature_splits(model, splits):
        out["splits"][split] = split_result(model, cache, ds, task, other, pairs, np.random.default_rng(seed))
    return out


def markdown(task: str, other: str, res: dict[str, Any], surrogate: bool = False) -> str:
    sim = res["similarity"]
    note = ["Surrogate encoder (seeded random init): these tokens are not DINOv3's.", ""] if surrogate else []
    lines = [*note, f"{task}'s pairs scored under its own prompts and under {other}'s.", "",
             "| cosine similarity | within a task | across the two |", "|---|---|---|",
             *(f"| {k} | {sim[f'{k}_within_task']:.3f} | {sim[f'{k}_across_tasks']:.3f} |"
               for k in ("goal_embedding", "film")), "",
             "| split | prompt | prompt of | accuracy | accuracy, dr >= 0.7 |", "|---|---|---|---|---|"]
    for split, s in res["splits"].items():
        for p, v in s["accuracy"].items():
            big = "n/a" if v["dr_ge_0.7"] is None else f"{v['dr_ge_0.7']:.3f}"
            lines.append(f"| {split} | {p} | {v['prompt_of']} | {v['all']:.3f} | {big} |")
    lines += ["", "| split | frames | pairs | pairs with dr >= 0.7 | Spearman(own-prompt score, other-prompt score) |",
              "|---|---|---|---|---|",
              *(f"| {k} | {s['frames']} | {s['pairs']} | {s['pairs_dr_ge_0.7']} | {s['spearman_own_vs_other']:.3f} |"
                for k, s in res["splits"].items())]
    return "\n".join(lines) + "\n"


def _portable(path: Path) -> str:
    # a record names what it read as given from the checkout's root, never by this machine's absolute path
    return path.name if path.is_absolute() else path.as_posix()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_split_arguments(p)
    p.add_argument("--task", help="whose pairs to score")
    p.add_argument("--other", help="the task whose prompts are swapped in")
    args = p.parse_args(argv)
    out = Path(args.out)
    if args.from_json:
        meta = json.loads(args.from_json.read_text())
    else:
        if not (args.model and args.eval and args.task and args.other):
            p.error("pass MODEL --eval DATASET --task TASK --other TASK (or --from-json an earlier <out>.json)")
        splits = splits_of(args)
        model = RewardModel.from_pretrained(args.model)
        meta = {"about": __doc__.split("\n\n")[0], "model": _portable(Path(args.model)), "task": args.task,
                "other": args.other, "encoder_surrogate": bool(model.config.surrogate),
                "datasets": {k: _portable(v[0]) for k, v in splits.items()},
                "pairs": args.pairs, "seed": args.seed,
                "results": run(model, splits, args.task, args.other, args.pairs, args.seed)}
        out.parent.mkdir(parents=True, exist_ok=True)
        out.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
    text = markdown(meta["task"], meta["other"], meta["results"], meta.get("encoder_surrogate", False))
    out.with_suffix(".md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

"""Do a frozen encoder's tokens hold what a task's reward needs? A linear probe against the best trivial baseline.

A head that loses to a trivial baseline on a task (door-lock-v3 in every 64 px surrogate head so far) may fail
for want of training or for want of information: the frames may not show what the reward reads. This script fits,
per task, a ridge regression from the frozen tokens of both training views (concatenated, flattened) to the
normalised analytic reward of the task's training frames, and a gradient-boosted regressor from the exact
simulator state. It scores both, with the trivial baselines, by pairwise accuracy on the same 20,000 random
pairs (|dr| >= 0.01) of the evaluation set's frames, as ``rdino evaluate`` does. The ridge penalty is chosen on
a fifth of the training trajectories, held out.

If the probe beats the baseline, the tokens carry the information and the head's training is the gap; if it does
not, while the state does, the frames at this resolution and encoder are the likely limit.

  python -m research.feature_probe --train runs/head-v4/data/train --eval runs/head-v4/data/eval \
      --tasks door-lock-v3 --out research/results/rl-grid-s345/head-candidate-v4/feature_probe
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor
from sklearn.linear_model import Ridge

from research.tau_ceiling import task_frames
from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.evaluation.evaluate import baseline_scores
from rewarding_dino_gym.evaluation.metrics import pairwise_accuracy, sample_pairs
from rewarding_dino_gym.features.embed import FeatureCache

ALPHAS = (1.0, 10.0, 100.0, 1000.0, 10000.0)


def tokens(ds: Dataset, cache: FeatureCache, rows: np.ndarray, cameras: list[str]) -> np.ndarray:
    """(frames, views x tokens x dim) float32: the cached tokens of ``rows``, views concatenated."""
    at = cache.cache_rows(rows)
    return np.concatenate([np.asarray(cache.tokens[c][at], np.float32).reshape(len(rows), -1) for c in cameras],
                          axis=1)


def accuracy(pred: np.ndarray, reward: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Share of pairs (a, b) whose order ``pred`` gets right (ties count half), as ``rdino evaluate`` counts it."""
    return pairwise_accuracy(pred[a], pred[b], reward[a], reward[b])


def pick_alpha(x: np.ndarray, r: np.ndarray, traj: np.ndarray, seed: int) -> float:
    """The ridge penalty with the best pairwise accuracy on a held-out fifth of the training trajectories."""
    rng = np.random.default_rng(seed)
    ids = np.unique(traj)
    held = np.isin(traj, rng.choice(ids, max(1, len(ids) // 5), replace=False))
    a, b = sample_pairs(np.zeros(int(held.sum())), r[held], 5000, rng)
    scores = {alpha: accuracy(Ridge(alpha=alpha).fit(x[~held], r[~held]).predict(x[held]), r[held], a, b)
              for alpha in ALPHAS}
    return max(scores, key=scores.get)


def probe_task(train: Dataset, eval_ds: Dataset, task: str, seed: int = 0) -> dict:
    """One task's row: probe, state regressor and baselines on the same evaluation pairs."""
    cams = list(train.cameras)
    tc, ec = FeatureCache(train.root / "features"), FeatureCache(eval_ds.root / "features")
    tr = train.task_rows(task, kept_only=True)
    ev = eval_ds.task_rows(task)
    x_tr, x_ev = tokens(train, tc, tr, cams), tokens(eval_ds, ec, ev, cams)
    r_tr, r_ev = train.index["reward_norm"][tr], eval_ds.index["reward_norm"][ev]
    alpha = pick_alpha(x_tr, r_tr, train.index["traj"][tr], seed)
    ridge = Ridge(alpha=alpha).fit(x_tr, r_tr)
    probe = ridge.predict(x_ev)
    a_tr, b_tr = sample_pairs(np.zeros(len(tr)), r_tr, 20000, np.random.default_rng(seed))
    f_tr = task_frames(train, task)
    f_tr_kept = train.index["kept"][train.task_rows(task)].astype(bool)
    state = HistGradientBoostingRegressor(random_state=seed).fit(f_tr["state"][f_tr_kept], f_tr["reward"][f_tr_kept])
    state_pred = state.predict(task_frames(eval_ds, task)["state"])
    a, b = sample_pairs(np.zeros(len(ev)), r_ev, 20000, np.random.default_rng(seed))
    base = {k: accuracy(v, r_ev, a, b) for k, v in baseline_scores(eval_ds.index, ev).items()}
    return {"task": task, "pairs": int(len(a)), "train_frames": int(len(tr)), "ridge_alpha": alpha,
            "token_probe": accuracy(probe, r_ev, a, b),
            "token_probe_train": accuracy(ridge.predict(x_tr), r_tr, a_tr, b_tr),
            "state_regressor": accuracy(state_pred, r_ev, a, b), "baselines": base,
            "encoder_surrogate": bool(tc.encoder_spec.surrogate)}


def table(rows: list[dict]) -> list[str]:
    lines = ["| task | token probe (on its training frames) | exact-state regressor | best trivial baseline |",
             "|---|---|---|---|"]
    for r in rows:
        best = max(r["baselines"], key=r["baselines"].get)
        lines.append(f"| {r['task']} | {r['token_probe']:.3f} ({r['token_probe_train']:.3f}) | "
                     f"{r['state_regressor']:.3f} | {r['baselines'][best]:.3f} ({best}) |")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--train", type=Path, required=True, help="training dataset (with its features/ cache)")
    p.add_argument("--eval", type=Path, required=True, help="evaluation dataset (with its features/ cache)")
    p.add_argument("--tasks", nargs="+", required=True)
    p.add_argument("--out", type=Path, required=True, help="writes OUT.json and OUT.md")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    train, eval_ds = Dataset(a.train), Dataset(a.eval)
    rows = [probe_task(train, eval_ds, t, a.seed) for t in a.tasks]
    note = ("Surrogate encoder (seeded random init): these tokens are not DINOv3's.\n\n"
            if rows and rows[0]["encoder_surrogate"] else "")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    record = {"train": str(a.train), "eval": str(a.eval), "seed": a.seed, "tasks": rows}
    a.out.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
    a.out.with_suffix(".md").write_text(note + "\n".join(table(rows)) + "\n")
    print(note + "\n".join(table(rows)))


if __name__ == "__main__":
    main()

"""How well can a potential of the exact state rank a task's random trajectories, learnt from the same data?

The RL grid asks its head for Kendall tau >= 0.3 on random trajectories of each task (issue 20). A head sees
images, so it can at best recover the simulator state; but some Meta-World rewards also read the *action* (door-open
v3: ``2 * hamacher(ready_to_open(s), grab_effort(a))`` with ``grab_effort = (a[3] + 1) / 2``), which no potential
phi(s) can see. This script measures, from a collected dataset and without images, what a gradient-boosted
regressor on the exact simulator state (Meta-World's 39 dims; any env's observation; far more than 64 px carry)
reaches when fitted to the normalised analytic reward of a task's training frames and scored like the head (Kendall
tau-b per random trajectory of the evaluation split, and in 5-fold cross-validation over the training split's random
trajectories, grouped by trajectory). The same regressor given the action too shows how much of the ranking the
action carries. Where the reward is a function of the state alone, this is a reference for what the data teach, not
a bound: the reward itself would rank perfectly; where it reads the action, state-only and state+action differ.

  python -m research.tau_ceiling --train runs/cpu-rl-24task/data/train --eval runs/cpu-rl-24task/data/eval \
      --out research/results/rl-grid/head-candidates/tau_ceiling
  # the committed table again, from its JSON alone
  python -m research.tau_ceiling --from-json research/results/rl-grid/head-candidates/tau_ceiling.json \
      --out research/results/rl-grid/head-candidates/tau_ceiling
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor
from sklearn.model_selection import GroupKFold

from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.evaluation.metrics import kendall_tau_b

GRID_TASKS = ("assembly-v3", "button-press-topdown-v3", "door-open-v3", "drawer-open-v3", "faucet-close-v3",
              "plate-slide-v3", "window-close-v3", "window-open-v3")


def task_frames(ds: Dataset, task: str) -> dict[str, np.ndarray]:
    """State, action, normalised reward, trajectory id, policy kind and step of every frame of ``task``."""
    rows = ds.task_rows(task)
    ix = ds.index
    state = action = None  # sized from the first shard: Meta-World's 39 + 4 dims, or any env's own
    shard, frame = ix["shard"][rows], ix["frame"][rows]
    for s in np.unique(shard):
        sel = shard == s
        with np.load(ds.shards[int(s)].path, allow_pickle=False) as z:
            if state is None:
                state = np.empty((len(rows), z["state"].shape[1]), np.float32)
                action = np.empty((len(rows), z["action"].shape[1]), np.float32)
            state[sel], action[sel] = z["state"][frame[sel]], z["action"][frame[sel]]
    return {"state": state, "action": action, "reward": ix["reward_norm"][rows], "traj": ix["traj"][rows],
            "random": ix["policy"][rows] == 0, "step": ix["step"][rows]}


def random_taus(pred: np.ndarray, f: dict[str, np.ndarray], mask: np.ndarray) -> list[float]:
    """Kendall tau-b of ``pred`` against the reward per random trajectory among ``mask``'s frames."""
    out = []
    for t in np.unique(f["traj"][mask & f["random"]]):
        m = f["traj"] == t
        order = np.argsort(f["step"][m])
        tau = kendall_tau_b(pred[m][order], f["reward"][m][order])
        if np.isfinite(tau):
            out.append(tau)
    return out


def features(f: dict[str, np.ndarray], with_action: bool) -> np.ndarray:
    return np.c_[f["state"], f["action"]] if with_action else f["state"]


def ceiling(train: dict[str, np.ndarray], ev: dict[str, np.ndarray], with_action: bool,
            seed: int = 0) -> dict[str, float | list[float]]:
    """Taus of a state (or state + action) regressor: held-out split, and 5-fold CV on training trajectories."""
    def fit(x: np.ndarray, y: np.ndarray) -> HistGradientBoostingRegressor:
        return HistGradientBoostingRegressor(max_iter=300, random_state=seed).fit(x, y)

    xt, xe = features(train, with_action), features(ev, with_action)
    held_out = random_taus(fit(xt, train["reward"]).predict(xe), ev, np.ones(len(xe), bool))
    cv: list[float] = []
    for tr, te in GroupKFold(n_splits=5).split(xt, groups=train["traj"]):
        pred = np.zeros(len(xt))
        pred[te] = fit(xt[tr], train["reward"][tr]).predict(xt[te])
        mask = np.zeros(len(xt), bool)
        mask[te] = True
        cv += random_taus(pred, train, mask)
    return {"eval": held_out, "eval_mean": float(np.mean(held_out)), "cv": cv, "cv_mean": float(np.mean(cv))}


def markdown(results: dict[str, dict]) -> str:
    """The table of ``<out>.json``'s ``tasks``: mean taus per task, the trajectories they are over in brackets."""
    lines = ["| task | state-only tau, eval | state-only tau, 5-fold CV | state+action tau, eval | "
             "state+action, CV | head tau random |", "|---|---|---|---|---|---|"]
    for task, r in results.items():
        h = "" if r["head_tau_random"] is None else f"{r['head_tau_random']:.3f}"
        lines.append(f"| {task} | {r['state']['eval_mean']:.3f} ({len(r['state']['eval'])} traj.) | "
                     f"{r['state']['cv_mean']:.3f} "
                     f"({len(r['state']['cv'])} traj.) | {r['state_action']['eval_mean']:.3f} | "
                     f"{r['state_action']['cv_mean']:.3f} | {h} |")
    return "\n".join(lines) + "\n"


def measure(args: argparse.Namespace) -> dict[str, dict]:
    """Fit and score the regressors per task on the datasets ``args`` names."""
    train_ds, eval_ds = Dataset(args.train), Dataset(args.eval)
    head = {}
    if args.report:
        head = {t["task"]: t["tau_mean"]["random"] for t in json.loads(Path(args.report).read_text())["tasks"]}
    results = {}
    for task in args.tasks:
        tr, ev = task_frames(train_ds, task), task_frames(eval_ds, task)
        results[task] = {"state": ceiling(tr, ev, False), "state_action": ceiling(tr, ev, True),
                         "head_tau_random": head.get(task)}
        r = results[task]
        print(f"{task}: state {r['state']['eval_mean']:.3f} (cv {r['state']['cv_mean']:.3f}), "
              f"state+action {r['state_action']['eval_mean']:.3f}, head {r['head_tau_random']}")
    return results


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--train", help="training dataset (rdino collect)")
    p.add_argument("--eval", help="evaluation dataset (its random trajectories are scored)")
    p.add_argument("--tasks", nargs="+", default=list(GRID_TASKS))
    p.add_argument("--report", help="an rdino evaluate report.json, for the head's own tau beside the ceiling")
    p.add_argument("--from-json", type=Path, help="only rewrite <out>.md from an earlier run's <out>.json (the "
                   "committed tables regenerate without the datasets)")
    p.add_argument("--out", required=True, help="output stem: writes <out>.json and <out>.md")
    args = p.parse_args(argv)
    out = Path(args.out)
    if args.from_json:
        results = json.loads(args.from_json.read_text())["tasks"]
    elif args.train and args.eval:
        results = measure(args)
        out.parent.mkdir(parents=True, exist_ok=True)
        meta = {"about": __doc__.split("\n\n")[0], "train": Path(args.train).name, "eval": Path(args.eval).name,
                "regressor": "sklearn HistGradientBoostingRegressor(max_iter=300, random_state=0)",
                "tasks": results}
        out.with_suffix(".json").write_text(json.dumps(meta, indent=1))
    else:
        p.error("pass --train DATASET --eval DATASET (or --from-json an earlier <out>.json)")
    out.with_suffix(".md").write_text(markdown(results))
    print(markdown(results), end="")


if __name__ == "__main__":
    main()

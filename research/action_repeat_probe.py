"""How far does the random policy move a task's label, per action repeat? (Choosing a task's ``action_repeat``.)

The random half of a dataset only teaches a head (and only tests its Kendall tau) where the label moves along a
random trajectory: pairs closer than ``min_delta`` (0.01 of the task's reward range) are never trained on, and a
trajectory whose label spans less than that is ranked on noise. The paper tunes one collection hyperparameter per
task, the random policy's action repeat; this script measures what each choice gives, with no rendering (env
steps only), so the choice is made on the data, not on a head's score.

    MUJOCO_GL=egl python -m research.action_repeat_probe --task-file examples/robosuite/lift.json \
        --repeats 1 5 10 20 --episodes 8 --max-steps 150

The reward range is the min..max over these random episodes and ``--expert-episodes`` expert ones (as collection
normalises: per task, over the whole dataset). Prints a markdown table; ``--out FILE.json`` also writes it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rewarding_dino_gym.collect.collector import ExpertSwitchPolicy, RandomRepeatPolicy, run_episode
from rewarding_dino_gym.common.defaults import DEFAULT_MIN_DELTA
from rewarding_dino_gym.tasks.catalogue import get_task
from rewarding_dino_gym.tasks.factory import expert_policy
from rewarding_dino_gym.tasks.spec import TaskSpec


def rollout(spec: TaskSpec, policy: object, seed: int, max_steps: int) -> np.ndarray:
    """The label along one episode of ``policy``, read as collection reads it (``collect.run_episode``, no renders)."""
    env = spec.make_env(seed=seed)
    try:
        return np.asarray(run_episode(env, policy, None, max_steps, spec.tcp_fn())["reward"])
    finally:
        env.close()


def span_stats(trajs: list[np.ndarray], lo: float, hi: float, min_delta: float) -> dict[str, float]:
    """Per random trajectory: the label's span as a fraction of the task's range, and the share of its step
    pairs at least ``min_delta`` apart (those a head trains on and tau can rank on more than noise)."""
    scale = max(hi - lo, 1e-12)
    spans, usable = [], []
    for r in trajs:
        n = (r - lo) / scale
        spans.append(float(n.max() - n.min()))
        d = np.abs(n[:, None] - n[None])[np.triu_indices(len(n), 1)]
        usable.append(float((d >= min_delta).mean()) if len(d) else 0.0)
    return {"median_span": float(np.median(spans)), "min_span": float(np.min(spans)),
            "trajs_span_ge_0.05": float(np.mean(np.asarray(spans) >= 0.05)),
            "pairs_ge_min_delta": float(np.mean(usable))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--task", help="a catalogue task name")
    src.add_argument("--task-file", type=Path, help="a task file (TaskSpec JSON)")
    ap.add_argument("--repeats", type=int, nargs="+", default=[1, 5, 10, 20])
    ap.add_argument("--episodes", type=int, default=8, help="random episodes per repeat")
    ap.add_argument("--expert-episodes", type=int, default=2, help="expert episodes for the reward range")
    ap.add_argument("--max-steps", type=int, default=150)
    ap.add_argument("--min-delta", type=float, default=DEFAULT_MIN_DELTA)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args()
    spec = TaskSpec.from_file(a.task_file) if a.task_file else get_task(a.task)
    env = spec.make_env(seed=a.seed)
    low, high = env.action_space.low, env.action_space.high
    env.close()
    rng = np.random.default_rng(a.seed)
    random = {n: [rollout(spec, RandomRepeatPolicy(low, high, n, rng), a.seed + 1000 * n + e, a.max_steps)
                  for e in range(a.episodes)] for n in a.repeats}
    expert = [rollout(spec, ExpertSwitchPolicy(expert_policy(spec), RandomRepeatPolicy(low, high, 1, rng), low,
                                               high), a.seed + 10**6 + e, a.max_steps)
              for e in range(a.expert_episodes)]
    every = np.concatenate([r for trajs in random.values() for r in trajs] + expert)
    lo, hi = float(every.min()), float(every.max())
    rows = [{"action_repeat": n, **span_stats(trajs, lo, hi, a.min_delta)} for n, trajs in random.items()]
    print(f"{spec.name}: label range {lo:.4g}..{hi:.4g} over {a.episodes} random episodes per repeat and "
          f"{a.expert_episodes} expert ones, {a.max_steps} steps\n")
    print("| action repeat | median span (of range) | min span | random trajectories spanning >= 0.05 | "
          f"step pairs >= {a.min_delta} apart |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['action_repeat']} | {r['median_span']:.3f} | {r['min_span']:.3f} | "
              f"{r['trajs_span_ge_0.05']:.2f} | {r['pairs_ge_min_delta']:.2f} |")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"task": spec.name, "range": [lo, hi], "episodes": a.episodes,
                                     "max_steps": a.max_steps, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()

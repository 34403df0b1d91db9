"""Collection speed: env make, default vs fast render, steps/s vs the floor (env.step + 2 fast renders), 1 vs 2
workers.

Usage: python benchmarks/bench_collect.py [--steps 150] [--task drawer-open-v3]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import best_time, machine, table

from rewarding_dino_gym.collect.collector import CollectConfig, RandomRepeatPolicy, collect, run_episode
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.tasks.factory import make_metaworld_env, tcp_position

CAMS = ("gripperPOV", "corner")


def render_times(task: str) -> list[list[object]]:
    rows = []
    envs = {fast: make_metaworld_env(task, seed=0) for fast in (False, True)}  # separate models: MSAA is per context
    for env in envs.values():
        env.reset()
    for size in (224, 512):
        t = {}
        for fast, env in envs.items():
            r = MultiViewRenderer(RenderSpec(cameras=("corner",), width=size, height=size, fast=fast))
            t[fast] = best_time(lambda: r.render(env), repeats=15, warmup=2)
        rows.append([size, f"{1e3 * t[False]:.1f}", f"{1e3 * t[True]:.1f}", f"{t[False] / t[True]:.1f}x"])
    return rows


def make_times(task: str) -> list[list[object]]:
    """Meta-World's own ``gym.make`` (it builds MT1's 50 variants every time) vs ``make_metaworld_env`` (memoised
    per process, so a process's second env of a task and seed skips them)."""
    make_metaworld_env(task, seed=0)  # the memo filled, imports and caches warm
    plain = best_time(lambda: gym.make("Meta-World/MT1", env_name=task, seed=0, disable_env_checker=True), repeats=5)
    ours = best_time(lambda: make_metaworld_env(task, seed=0), repeats=5)
    return [["gym.make('Meta-World/MT1')", f"{1e3 * plain:.0f}", "1.00"],
            ["make_metaworld_env (variants memoised)", f"{1e3 * ours:.0f}", f"{plain / ours:.2f}x"]]


def steps_vs_floor(task: str, steps: int) -> list[list[object]]:
    env = make_metaworld_env(task, seed=1)
    spec = RenderSpec(cameras=CAMS, width=224, height=224)
    r = MultiViewRenderer(spec)
    env.reset()
    rng = np.random.default_rng(0)

    def floor() -> None:
        env.reset()
        for _ in range(steps):
            env.step(rng.uniform(-1, 1, 4))
            r.render(env)

    def episode() -> None:
        pol = RandomRepeatPolicy(env.action_space.low, env.action_space.high, 10, rng)
        run_episode(env, pol, r, steps, tcp_position)

    t_floor, t_ep = best_time(floor, repeats=3), best_time(episode, repeats=3)
    return [["floor: env.step + 2 fast renders", f"{steps / t_floor:.1f}", "1.00"],
            ["run_episode (policy + record + 2 renders)", f"{steps / t_ep:.1f}", f"{t_floor / t_ep:.2f}"]]


def workers_scaling(tasks: list[str], steps: int) -> tuple[list[list[object]], float]:
    rows, base, kept = [], None, 0.0
    for workers in (1, 2):
        out = Path(tempfile.mkdtemp(prefix="bench_collect_"))
        cfg = CollectConfig(out=out, tasks=tasks, random_episodes=1, expert_episodes=1, max_steps=steps,
                            episodes_per_chunk=1, workers=workers,
                            render=RenderSpec(cameras=CAMS, width=224, height=224))
        t = time.perf_counter()
        stats = collect(cfg, progress=False)
        dt = time.perf_counter() - t
        sps = stats["frames"] / dt
        base = base or sps
        kept = stats["kept"] / stats["frames"]
        rows.append([workers, stats["frames"], f"{dt:.1f}", f"{sps:.1f}", f"{sps / base:.2f}x"])
        shutil.rmtree(out)
    return rows, kept


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--task", default="drawer-open-v3")
    ap.add_argument("--steps", type=int, default=150)
    args = ap.parse_args()
    print(f"# Collection benchmarks — {machine()}")
    print("\n## Env make (ms), the second env of one task and seed in a process")
    print(table(["make", "ms", "speed-up"], make_times(args.task)))
    print("\n## Render time per camera (ms), Meta-World corner camera")
    print(table(["size", "default", "fast", "speed-up"], render_times(args.task)))
    print(f"\n## Collection steps/s, 2 cameras at 224, {args.steps}-step random episode")
    print(table(["loop", "steps/s", "vs floor"], steps_vs_floor(args.task, args.steps)))
    print("\n## Whole collection (shards written, index built), 2 tasks x 2 episodes, 1 vs 2 workers")
    rows, kept = workers_scaling([args.task, "door-open-v3"], args.steps)
    print(table(["workers", "frames", "seconds", "steps/s", "scaling"], rows))
    print(f"(kept after dedup: {kept:.1%})")


if __name__ == "__main__":
    main()

"""Your own MuJoCo env through the package: a ``TaskSpec``, ``register_task``, then ``gym.make`` of its ids.

A task spec says how to make the env, what a head learns to rank (its label: here the env's own dense reward), the
success test of the sparse base reward, the tool-centre point (collection's deduplication) and the views. Here it
is gymnasium's Reacher, which names no cameras, so the spec adds two virtual ones, and whose success test is
written below. ``register_task`` makes three ids: ``RewardingDINO/reacher-v0`` (success + PBRS with a head trained
on the task), ``-sparse-v0`` (the success alone) and ``-dense-v0`` (the label as the reward), seeded and
vectorised (``gym.make_vec``) as the catalogue's ids.

  python examples/own_env.py                               # the sparse and dense ids, and the views a head sees
  python examples/own_env.py --head runs/reacher/best   # the shaped id, with a head trained on this task

To train that head, save the spec as a task file (``json.dumps(spec.to_dict())``) with ``success`` naming an
importable module (``my_pkg.reacher:reached``; this script's functions exist in this process only), then
``rdino collect --task-files reacher.json ...``, ``rdino embed``, ``rdino train`` (README: Train your own head).
"""

from __future__ import annotations

import argparse
import os
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: render without a display

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

from rewarding_dino_gym import MultiViewRenderer, RenderSpec, TaskSpec, register_task  # noqa: E402


def reached(env: gym.Env) -> bool:
    """The success test: the fingertip within 2 cm of the target."""
    u = env.unwrapped
    return bool(np.linalg.norm(u.get_body_com("fingertip") - u.get_body_com("target")) < 0.02)


def reacher_spec() -> TaskSpec:
    # the spec names code by import path, so it is plain data (recorded in datasets and heads); this module's name
    # is __main__ when run as a script
    return TaskSpec(name="reacher", env="Reacher-v5", prompts=("touch the red dot with the tip of the arm",),
                    success=f"{__name__}:reached", tcp="body:fingertip", cameras=("top", "tip"),
                    virtual_cameras={"top": {"lookat": [0, 0, 0], "distance": 0.8, "elevation": -90},
                                     "tip": {"body": "fingertip", "body_pos": [0, 0, 0.25]}})


def random_episode(env_id: str, steps: int, seed: int, **kwargs: Any) -> dict[str, list[float]]:
    """``steps`` random actions in ``gym.make(env_id)``: the reward, success and (shaped id) potential per step."""
    env = gym.make(env_id, seed=seed, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    out: dict[str, list[float]] = {"reward": [], "success": [], "potential": []}
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out["reward"].append(float(reward))
        out["success"].append(float(info["success"]))
        out["potential"].append(float(info.get("rdino/potential", np.nan)))
        if terminated or truncated:
            break
    env.close()
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--head", default=None, help="a head trained on this task: also run the shaped id")
    p.add_argument("--steps", type=int, default=50, help="random steps per id")
    p.add_argument("--size", type=int, default=64, help="the views' size in pixels")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    spec = reacher_spec()
    shaped, sparse, dense = register_task(spec)
    print(f"registered {shaped}, {sparse}, {dense}")
    result: dict[str, Any] = {"ids": [shaped, sparse, dense]}
    for env_id in (sparse, dense):
        result[env_id] = ep = random_episode(env_id, a.steps, a.seed)
        print(f"{env_id}: return {sum(ep['reward']):.3f}, success at any step: {max(ep['success']) > 0}")
    env = gym.make(sparse, seed=a.seed)
    env.reset(seed=a.seed)
    # the views a head of this task sees: the spec's cameras, at the size collection renders
    result["views"] = MultiViewRenderer(RenderSpec(width=a.size, height=a.size, **spec.render_overrides())).render(env)
    env.close()
    print(f"views {spec.cameras}: {[v.shape for v in result['views']]}")
    if a.head:
        result[shaped] = ep = random_episode(shaped, a.steps, a.seed, head=a.head)
        print(f"{shaped}: shaped return {sum(ep['reward']):.3f}, potential {ep['potential'][0]:.3f} -> "
              f"{ep['potential'][-1]:.3f}")
    return result


if __name__ == "__main__":
    main()

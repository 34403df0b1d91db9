"""The two views the reward model sees on pick-cube (gripper + corner camera, fast mode) along an expert episode.

  python examples/pick_cube_views.py --out examples/results/pick-cube/views.png
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")



def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rewarding_dino_gym.rendering.renderer import MultiViewRenderer, RenderSpec
    from rewarding_dino_gym.tasks.pick_cube import PickCubeEnv, PickCubeExpert

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("examples/results/pick-cube/views.png"))
    p.add_argument("--size", type=int, default=224)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, nargs="+", default=[0, 15, 30, 60])
    a = p.parse_args()
    env, expert = PickCubeEnv(), PickCubeExpert()
    cams = ("gripperPOV", "corner")
    renderer = MultiViewRenderer(RenderSpec(cameras=cams, width=a.size, height=a.size))
    obs, info = env.reset(seed=a.seed)
    shots, reward = {}, 0.0
    for t in range(max(a.steps) + 1):
        if t in a.steps:
            shots[t] = (renderer.render(env), reward, bool(info["success"]))
        obs, reward, _, _, info = env.step(expert.get_action(obs))
    fig, axes = plt.subplots(2, len(a.steps), figsize=(2.6 * len(a.steps), 5.4))
    for j, t in enumerate(a.steps):
        frames, r, ok = shots[t]
        for i, cam in enumerate(cams):
            axes[i, j].imshow(frames[i])
            axes[i, j].set_xticks([])
            axes[i, j].set_yticks([])
            if j == 0:
                axes[i, j].set_ylabel(cam)
        axes[0, j].set_title(f"step {t}: reward {r:.2f}" + (" (success)" if ok else ""), fontsize=9)
    fig.suptitle("pick-cube (Franka, gymnasium-robotics model): the expert's episode, seed "
                 f"{a.seed}; reward in [0, 1]", fontsize=10)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=90)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()

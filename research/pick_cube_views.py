"""The two views the reward model sees on pick-cube (gripper + corner camera, fast mode) along an expert episode.

  python -m research.pick_cube_views --out research/results/pick-cube/views.png
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering

import matplotlib  # noqa: E402
import numpy as np  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rewarding_dino_gym.rendering.renderer import MultiViewRenderer, RenderSpec  # noqa: E402
from rewarding_dino_gym.tasks.pick_cube import PickCubeEnv, PickCubeExpert  # noqa: E402

CAMERAS = ("gripperPOV", "corner")
OUT = Path(__file__).resolve().parent / "results" / "pick-cube" / "views.png"


def expert_shots(steps: list[int], size: int, seed: int) -> dict[int, tuple[list[np.ndarray], float, bool]]:
    """Step -> (the views, the reward that led there, success) along the scripted expert's episode."""
    env, expert = PickCubeEnv(), PickCubeExpert()
    renderer = MultiViewRenderer(RenderSpec(cameras=CAMERAS, width=size, height=size))
    obs, info = env.reset(seed=seed)
    shots, reward = {}, 0.0
    for t in range(max(steps) + 1):
        if t in steps:
            shots[t] = (renderer.render(env), reward, bool(info["success"]))
        obs, reward, _, _, info = env.step(expert.get_action(obs))
    env.close()
    return shots


def plot(shots: dict[int, tuple[list[np.ndarray], float, bool]], seed: int, out: Path) -> Path:
    steps = sorted(shots)
    fig, axes = plt.subplots(2, len(steps), figsize=(2.6 * len(steps), 5.4), squeeze=False)
    for j, t in enumerate(steps):
        frames, r, ok = shots[t]
        for i, cam in enumerate(CAMERAS):
            axes[i, j].imshow(frames[i])
            axes[i, j].set_xticks([])
            axes[i, j].set_yticks([])
            if j == 0:
                axes[i, j].set_ylabel(cam)
        axes[0, j].set_title(f"step {t}: reward {r:.2f}" + (" (success)" if ok else ""), fontsize=9)
    fig.suptitle(f"pick-cube (Franka, gymnasium-robotics model): the expert's episode, seed {seed}; reward in "
                 "[0, 1]", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=OUT)
    p.add_argument("--size", type=int, default=224)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, nargs="+", default=[0, 15, 30, 60])
    a = p.parse_args(argv)
    out = plot(expert_shots(a.steps, a.size, a.seed), a.seed, a.out)
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    main()

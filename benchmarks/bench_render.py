"""Render cost of one Meta-World view by triangle budget (RenderSpec.mesh_keep) and by geoms drawn, one run.

For each ``mesh_keep``: triangles in the model, ms per view (gripperPOV and corner, fast flags, MSAA off) at each
size, and the mean absolute pixel difference to the full meshes (0-255). Floor rows hide visual geoms instead
(MjvOption.geomgroup): the robot's group 1 (all of its meshes and primitives), then everything, so the cost left
after decimation can be put down to per-geom work (draw calls, state) rather than triangles or pixels.

  python benchmarks/bench_render.py [--task window-close-v3] [--sizes 64 224] [--frames 200]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from common import machine, table  # noqa: E402

from rewarding_dino_gym.rendering.meshes import simplified_model, triangle_count  # noqa: E402
from rewarding_dino_gym.tasks.factory import make_metaworld_env  # noqa: E402

CAMERAS = ("gripperPOV", "corner")
KEEPS = (1.0, 0.5, 0.2, 0.1, 0.05)


def time_view(renderer, data, camera: str, frames: int, option=None) -> tuple[float, np.ndarray]:
    import mujoco

    def once():
        renderer.update_scene(data, camera=camera, scene_option=option)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        return renderer.render()

    for _ in range(5):
        once()
    t = time.perf_counter()
    for _ in range(frames):
        img = once()
    return (time.perf_counter() - t) / frames * 1000, img.copy()


def main() -> None:
    import mujoco

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="window-close-v3")
    p.add_argument("--sizes", type=int, nargs="+", default=[64, 224])
    p.add_argument("--frames", type=int, default=200)
    a = p.parse_args()
    env = make_metaworld_env(a.task, seed=0)
    env.reset(seed=0)
    model, data = env.unwrapped.model, env.unwrapped.data
    model.vis.quality.offsamples = 0
    rows, full = [], {}
    group1 = int((model.geom_group == 1).sum())
    for size in a.sizes:
        for keep in KEEPS:
            m = simplified_model(model, keep)
            r = mujoco.Renderer(m, size, size)
            ms, diff = [], []
            for cam in CAMERAS:
                t, img = time_view(r, data, cam, a.frames)
                full.setdefault((size, cam), img)
                ms.append(t)
                diff.append(np.abs(img.astype(np.int16) - full[(size, cam)]).mean())
            r.close()
            rows.append([size, f"mesh_keep {keep:g}", model.ngeom, triangle_count(m), *(f"{t:.2f}" for t in ms),
                         f"{np.mean(ms):.2f}", f"{np.mean(diff):.1f}"])
        r = mujoco.Renderer(model, size, size)
        for label, groups in ((f"robot hidden (group 1, {group1} geoms)", [1]), ("all geoms hidden", range(6))):
            opt = mujoco.MjvOption()
            for g in groups:
                opt.geomgroup[g] = 0
            ms = [time_view(r, data, cam, a.frames, opt)[0] for cam in CAMERAS]
            drawn = model.ngeom - int(np.isin(model.geom_group, list(groups)).sum())
            rows.append([size, label, drawn, "-", *(f"{t:.2f}" for t in ms), f"{np.mean(ms):.2f}", "-"])
        r.close()
    env.close()
    print(f"{a.task}; {machine()}; llvmpipe, fast flags, MSAA off; {a.frames} frames per cell")
    print(table(["px", "meshes", "geoms", "triangles", "gripperPOV ms", "corner ms", "mean ms", "pixel diff"], rows))


if __name__ == "__main__":
    main()

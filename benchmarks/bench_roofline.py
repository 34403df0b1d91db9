"""Roofline of one shaped env step: each component measured alone, their floor beside the measured step, one run.

Components (surrogate ViT-S/16 weights; speed does not depend on them), window-close-v3, the model's two views:

* physics: a plain Meta-World ``env.step`` (no render);
* per view: the scene update (``mjv_updateScene`` + frustum culling), the draw (``mjr_render``, which returns
  before llvmpipe has finished) and the readback (``mjr_readPixels``, which waits for it), each after a physics
  step, as in an episode; beside them the same view with full meshes and no culling (0.1's render: the goal's
  reference);
* pipe: one sub-env's step result with its frames through a ``multiprocessing`` pipe (pickled, one way);
* encoder: one frame's share of a batched pass over 8 envs' frames, one thread (CPU time) and all threads;
* head, PBRS: per vector step of 8 envs.

Floors: 1 env = physics + its views + an encoder pass over its 2 frames + head + PBRS, in series. N envs on C
cores = (N x (physics + views + pipe) + one-thread encoder over 2N frames + head + PBRS) / C / N per env step:
every core busy all the time, no overlap lost. Measured beside them: PBRSRewardWrapper (1 env), SB3 SubprocVecEnv
+ PBRSVecEnvWrapper and gymnasium AsyncVectorEnv + PBRSVectorWrapper (8 envs each), and the 8-env async step
with full meshes and no culling (the goal's reference), and the async step overlapped in groups
(``PBRSVectorWrapper(overlap_groups=)``, :mod:`rewarding_dino_gym.shaping.overlap`).

The encoder runs in ``--precision`` (default ``auto``: what the library picks, int8 for the surrogate on a CPU
without native bf16 when the fast extra is installed; ``fp32``: 0.2's float32 eager path); 0.1's reference step is
always fp32 (0.1 had no other path). ``--threads N`` sets torch's (and so ONNX Runtime's) thread count for the
whole run, as the RL grid's ``--threads 1`` does.

Usage: python benchmarks/bench_roofline.py [--configs 64:4:0.2 224:12:1] [--steps 30] [--envs 8] [--overlap 2 4]
                                           [--precision auto|fp32|bf16|int8] [--threads N]
Run it under ``ATEN_CPU_CAPABILITY=avx2 DNNL_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2`` for the AVX2-only kind.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import os
import sys
import time
import warnings
from functools import partial
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table  # noqa: E402

from rewarding_dino_gym.model.encoders import EncoderSpec  # noqa: E402
from rewarding_dino_gym.model.precision import PRECISIONS  # noqa: E402
from rewarding_dino_gym.model.reward_model import RewardModel, RewardModelConfig  # noqa: E402
from rewarding_dino_gym.rendering.culling import CULL_ENV  # noqa: E402
from rewarding_dino_gym.rendering.renderer import RenderSpec, _get_renderer, cull_outside_frustum, mujoco  # noqa: E402
from rewarding_dino_gym.shaping.pbrs import pbrs  # noqa: E402
from rewarding_dino_gym.tasks.factory import make_metaworld_env  # noqa: E402

TASK, PROMPT, CORES = "window-close-v3", "close the window", os.cpu_count() or 1


def mean_time(fn, n: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n


def view_parts(spec: RenderSpec, steps: int, cull: bool) -> dict[str, list[float]]:
    """Per camera: [scene update, draw, readback] seconds, each frame rendered right after a physics step."""
    env = make_metaworld_env(TASK, seed=0)
    env.reset()
    model, data = env.unwrapped.model, env.unwrapped.data
    entry = _get_renderer(model, spec.width, spec.height, spec.fast, spec.mesh_keep)
    r = entry.renderer
    out = np.empty((spec.height, spec.width, 3), np.uint8)
    rng, parts = np.random.default_rng(0), {c: np.zeros(3) for c in spec.cameras}
    for k in range(steps + 1):
        env.step(rng.uniform(-1, 1, 4))
        entry.sync()
        for cam in spec.cameras:
            t0 = time.perf_counter()
            r.update_scene(data, camera=cam)
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            if cull:
                cull_outside_frustum(entry.geoms, entry.radii, spec.width / spec.height)
            t1 = time.perf_counter()
            mujoco.mjr_render(r._rect, r.scene, r._mjr_context)
            t2 = time.perf_counter()
            mujoco.mjr_readPixels(out, None, r._rect, r._mjr_context)
            t3 = time.perf_counter()
            if k:  # the first round warms up
                parts[cam] += (t1 - t0, t2 - t1, t3 - t2)
    return {c: list(v / steps) for c, v in parts.items()}


def _echo(conn) -> None:
    while (msg := conn.recv()) is not None:
        conn.send(msg)


def pipe_time(size: int, n_views: int, steps: int) -> float:
    """One way of a sub-env's (obs, reward, done, info with frames) through a pipe to a spawned process."""
    parent, child = mp.get_context("spawn").Pipe()
    proc = mp.get_context("spawn").Process(target=_echo, args=(child,), daemon=True)
    proc.start()
    msg = (np.zeros(39), 0.0, False, False, {"rdino/frames": [np.zeros((size, size, 3), np.uint8)] * n_views})
    t = mean_time(lambda: (parent.send(msg), parent.recv()), steps)
    parent.send(None)
    proc.join()
    return t / 2


def model_parts(model: RewardModel, n: int, steps: int) -> dict[str, float]:
    spec = model.config.render
    views = [np.zeros((n, spec.height, spec.width, 3), np.uint8) for _ in spec.cameras]
    goal = model.goal_embedding(PROMPT)
    threads = torch.get_num_threads()
    out = {}
    for t in (1, threads):
        torch.set_num_threads(t)
        out[f"encoder_{t}"] = mean_time(lambda: model.encode_views(views), steps) / (n * len(views))
    torch.set_num_threads(threads)
    tokens = model.encode_views(views)
    with torch.inference_mode():
        out["head"] = mean_time(lambda: model.head(tokens, goal), steps)
    phi, z = np.zeros(n), np.zeros(n, bool)
    out["pbrs"] = mean_time(lambda: pbrs(phi, phi, z, phi, 0.99, 10.0), steps)
    out["encoder_pass_1env"] = mean_time(lambda: model.encode_views([v[:1] for v in views]), steps)
    return out


def measured(model: RewardModel, n: int, steps: int) -> dict[str, float]:
    """Per env step: the single wrapper and the two 8-env vector paths (bench_wrapper's drivers)."""
    from bench_wrapper import batched, single_and_floor

    rng = np.random.default_rng(0)
    single, _ = single_and_floor(model, steps, rng)
    return {"1 env": single, f"{n} Subproc": batched(model, n, "subproc", steps, rng),
            f"{n} async": batched(model, n, "async", steps, rng)}


def overlapped_async(model: RewardModel, n: int, steps: int, groups: int) -> float:
    """8 async envs whose frames are encoded group by group while later groups step (``overlap_groups``)."""
    from bench_wrapper import per_step
    from gymnasium.vector import AutoresetMode

    from rewarding_dino_gym.shaping.gym_vector import PBRSVectorWrapper

    envs = PBRSVectorWrapper.from_env_fns([partial(make_metaworld_env, TASK, seed=20 + i) for i in range(n)], model,
                                          PROMPT, vectorization="async", autoreset_mode=AutoresetMode.SAME_STEP,
                                          overlap_groups=groups)
    envs.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (n, 4)).astype(np.float32)
    t = per_step(lambda: envs.step(actions), steps)
    envs.close()
    return t / n


def reference_async(cfg: RewardModelConfig, n: int, steps: int) -> float:
    """0.1's path: full meshes, no culling (workers inherit the switch), 8 async envs."""
    from bench_wrapper import batched

    os.environ[CULL_ENV] = "0"
    try:
        ref = dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, mesh_keep=1.0))
        return batched(RewardModel.from_config(ref), n, "async", steps, np.random.default_rng(0))
    finally:
        del os.environ[CULL_ENV]


def rows_for(size: int, depth: int, keep: float, args: argparse.Namespace) -> list[list[str]]:
    kwargs = {} if depth == 12 else {"depth": depth}
    cfg = RewardModelConfig(EncoderSpec(image_size=size, model_kwargs=kwargs),
                            render=RenderSpec(width=size, height=size, mesh_keep=keep))
    model, n = RewardModel.from_config(cfg), args.envs
    model.image_encoder.precision = args.precision
    label = f"{size} px, {depth} blocks, mesh_keep {keep:g}, {model.image_encoder.precision}"
    views = view_parts(cfg.render, args.steps * 4, cull=True)
    ref_views = view_parts(RenderSpec(width=size, height=size), args.steps * 4, cull=False)
    physics = mean_time(partial(_physics_step, make_metaworld_env(TASK, seed=3)), min(args.steps * 10, 400))
    pipe = pipe_time(size, len(cfg.render.cameras), args.steps * 4)
    mp_ = model_parts(model, n, args.steps)
    render = sum(sum(v) for v in views.values())
    ms = lambda s: f"{1e3 * s:.3f}"  # noqa: E731
    rows = [[label, "physics (env.step)", ms(physics), ""]]
    for cam, (scene, draw, read) in views.items():
        ref = sum(ref_views[cam])
        rows.append([label, f"view {cam}: scene + cull / draw / readback", f"{ms(scene)} / {ms(draw)} / {ms(read)}",
                     f"{ms(scene + draw + read)} = {(scene + draw + read) / ref:.2f}x of full meshes unculled "
                     f"({ms(ref)})"])
    ref_render = sum(sum(v) for v in ref_views.values())
    rows += [[label, "both views", ms(render), f"{render / ref_render:.2f}x of full meshes unculled "
              f"({ms(ref_render)}); goal <= 0.3 at 64 px"],
             [label, "pipe, one sub-env's step one way", ms(pipe), ""],
             [label, "encoder per frame, 1 thread / all", f"{ms(mp_['encoder_1'])} / "
              f"{ms(mp_[f'encoder_{torch.get_num_threads()}'])}", f"batch of {2 * n} frames"],
             [label, f"head, PBRS (per {n}-env step)", f"{ms(mp_['head'])}, {ms(mp_['pbrs'])}", ""]]
    floor1 = physics + render + mp_["encoder_pass_1env"] + mp_["head"] + mp_["pbrs"]
    floor_n = (n * (physics + render + pipe) + 2 * n * mp_["encoder_1"] + mp_["head"] + mp_["pbrs"]) / CORES / n
    for what, t in measured(model, n, args.steps).items():
        floor = floor1 if what == "1 env" else floor_n
        rows.append([label, f"measured step, {what} (per env step)", ms(t), f"floor {ms(floor)}: {t / floor:.2f}x"])
    t_async = float(rows[-1][2]) / 1e3
    for groups in args.overlap:
        t = overlapped_async(model, n, args.steps, groups)
        rows.append([label, f"measured step, {n} async overlapped in {groups} groups", ms(t),
                     f"floor {ms(floor_n)}: {t / floor_n:.2f}x; {t / t_async:.2f}x of one pass"])
    ref = reference_async(cfg, n, args.steps)
    rows.append([label, f"{n} async, full meshes unculled (0.1's path)", ms(ref),
                 f"now {t_async / ref:.2f}x of it; goal <= 0.5 and <= 1.3x floor at the RL configuration"])
    return rows


def _physics_step(env) -> None:
    if not hasattr(env, "_bench_started"):  # the first (warm-up) call resets; Meta-World truncates at 500 steps
        env.reset()
        env._bench_started = True
    env.step(np.zeros(4))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", nargs="+", default=["64:4:0.2", "224:12:1"], help="SIZE:DEPTH:MESH_KEEP")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--overlap", type=int, nargs="*", default=[2, 4],
                    help="also measure the async step overlapped in these numbers of groups (overlap_groups)")
    ap.add_argument("--precision", default="auto", choices=PRECISIONS,
                    help="the encoder's (0.1's reference step stays fp32)")
    ap.add_argument("--threads", type=int, default=None, help="torch (and ONNX Runtime) threads; default: torch's")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    warnings.simplefilter("ignore")
    rows = []
    for c in args.configs:
        size, depth, keep = c.split(":")
        rows += rows_for(int(size), int(depth), float(keep), args)
    print(f"# Roofline of a shaped env step, 2 views, encoder precision {args.precision}, {CORES} cores, "
          f"{torch.get_num_threads()} thread(s) ({TASK}) — {machine()}\n")
    print(table(["config", "component", "ms", "note"], rows))


if __name__ == "__main__":
    main()

"""Encoder processes side by side, as two learned PPO runs on one machine: torch threads per process, 1 vs all.

Each process encodes batches of 16 frames (8 envs x 2 views) at 64 px with the RL grid's encoder (the 4-block
surrogate ViT-S/16, precision auto), as a shaped run's main process does every vector step, for ``--seconds``
while the others do the same. Reported per thread count: the median and 90th-percentile ms per batch, batches/s
over all processes, and whether the tokens are the same bits as on one thread.

Usage: python benchmarks/bench_side_by_side.py [--processes 2] [--seconds 20]
"""

from __future__ import annotations

import argparse
import hashlib
import multiprocessing as mp
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table

BATCH, SIZE, DEPTH = 16, 64, 4


def encode_for(threads: int, seconds: float, start: mp.synchronize.Barrier, out: mp.Queue) -> None:
    """One process: build the encoder, wait for the others, then encode batches until ``seconds`` have passed."""
    import torch

    from rewarding_dino_gym.model.encoders import ImageEncoder
    from rewarding_dino_gym.model.precision import uses_bf16

    warnings.simplefilter("ignore")
    torch.set_num_threads(threads)
    enc = ImageEncoder(weights="random", image_size=SIZE, model_kwargs={"depth": DEPTH},
                       bf16=uses_bf16("auto", "cpu"))
    frames = np.random.default_rng(0).integers(0, 256, (BATCH, SIZE, SIZE, 3), dtype=np.uint8)
    tokens = enc.encode(frames)[0]  # warm-up, and the bits compared across thread counts
    start.wait()
    times, t_end = [], time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        t = time.perf_counter()
        enc.encode(frames)
        times.append(time.perf_counter() - t)
    out.put((times, hashlib.sha256(tokens.numpy().tobytes()).hexdigest()[:16]))


def side_by_side(threads: int, processes: int, seconds: float) -> tuple[list[float], set[str]]:
    """Per-batch wall times of every process, and the token hashes they got."""
    ctx = mp.get_context("spawn")
    start, out = ctx.Barrier(processes), ctx.Queue()
    procs = [ctx.Process(target=encode_for, args=(threads, seconds, start, out)) for _ in range(processes)]
    for p in procs:
        p.start()
    results = [out.get(timeout=600) for _ in procs]
    for p in procs:
        p.join()
    return [t for times, _ in results for t in times], {h for _, h in results}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--processes", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    rows, hashes, base = [], {}, None
    for threads in sorted({1, cores}):
        times, hashes[threads] = side_by_side(threads, args.processes, args.seconds)
        ms = 1e3 * np.array(times)
        rate = len(times) / args.seconds
        base = base or float(np.median(ms))
        rows.append([threads, args.processes, f"{np.median(ms):.1f}", f"{np.percentile(ms, 90):.1f}", f"{rate:.1f}",
                     f"{np.median(ms) / base:.1f}x"])
    same = len(set().union(*hashes.values())) == 1
    print(f"# {args.processes} encoder processes side by side (batch {BATCH}, {SIZE} px, {DEPTH} blocks, precision "
          f"auto, {args.seconds:g} s each) — {machine()}")
    print(table(["torch threads per process", "processes", "ms per batch (median)", "p90", "batches/s, all",
                 "median vs 1 thread"], rows))
    print(f"\ntokens the same bits on every thread count: {'yes' if same else 'NO'} {hashes}")


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")

"""Timing helpers shared by the benchmark scripts (not part of the package)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

os.environ.setdefault("MUJOCO_GL", "egl")


def best_time(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> float:
    """Median of ``repeats`` wall times after ``warmup`` calls, seconds."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    times.sort()
    return times[len(times) // 2]


def machine() -> str:
    import torch

    from rewarding_dino_gym.model.precision import describe_cpu

    cpu = describe_cpu()  # the CPU kind: vector flags, ISA caps in force, what ATen / oneDNN use, precision auto
    kind = (f"{cpu['cpu']} ({cpu['flags']}; caps {cpu['caps']}; ATen {cpu['aten']}, oneDNN {cpu['onednn']}; "
            f"precision auto = {cpu['precision_auto']})")
    dev = f"{torch.cuda.get_device_name(0)}, host {kind}" if torch.cuda.is_available() else kind
    return f"{dev}, torch {torch.__version__}, {torch.get_num_threads()} threads"


def table(headers: list[str], rows: list[list[object]]) -> str:
    cells = [[str(c) for c in r] for r in [headers, *rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    line = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"
    return "\n".join([line(cells[0]), "|" + "|".join("-" * (w + 2) for w in widths) + "|", *map(line, cells[1:])])

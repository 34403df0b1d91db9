"""torchrun DDP training (2 CPU ranks, gloo) equals one process drawing the same global batches; resume works."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import pytest
import torch
from safetensors.torch import load_file

from rewarding_dino_gym.training.ddp import task_groups
from rewarding_dino_gym.training.loop import TrainConfig, train
from tests.synthetic import write_fake_dataset, write_synthetic_cache

TASKS = ("drawer-open-v3", "door-open-v3", "button-press-topdown-v3")


@pytest.fixture(scope="module")
def cache(tmp_path_factory, tiny_encoder):
    root = tmp_path_factory.mktemp("ddp")
    ds = write_fake_dataset(root / "ds", tasks=TASKS, episodes=4, steps=16)
    return write_synthetic_cache(ds, tiny_encoder, root / "features")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


ARGS = ["--pairs-per-epoch", "1024", "--batch-size", "256", "--lr", "1e-3", "--lr-schedule", "cosine",
        "--device", "cpu", "--precision", "fp32", "--seed", "0"]


def torchrun(cache, out, epochs: int) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr", "127.0.0.1",
           "--master-port", str(free_port()), "-m", "rewarding_dino_gym.cli", "train", str(cache), "--out", str(out),
           "--epochs", str(epochs), *ARGS]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-4000:]
    return res


def test_task_groups_split_round_robin():
    assert task_groups([0, 1, 2], 2) == [[0, 2], [1]]
    with pytest.raises(ValueError, match="at least one task"):
        task_groups([0], 2)


def test_two_rank_ddp_equals_single_process_and_resumes(cache, tmp_path, monkeypatch):
    """A: 3 epochs under torchrun. B: one process (task_partitions=2) killed in epoch 3, resumed under torchrun.

    B's first two epochs are the single-process run and its last one a resumed DDP run, so A == B checks both
    that DDP equals one process at the same global batch and that a torchrun run resumes a checkpoint."""
    from rewarding_dino_gym.training import loop as train_mod

    torchrun(cache, tmp_path / "ddp", epochs=3)
    real = train_mod.train_epoch

    def killed_in_epoch_3(s, config, optimizer, epoch):
        if epoch == 3:
            raise KeyboardInterrupt
        return real(s, config, optimizer, epoch)

    monkeypatch.setattr(train_mod, "train_epoch", killed_in_epoch_3)
    single = TrainConfig(features=cache, out=tmp_path / "single", epochs=3, pairs_per_epoch=1024, batch_size=256,
                         lr=1e-3, lr_schedule="cosine", device="cpu", precision="fp32", seed=0, task_partitions=2,
                         preset="cpu-small")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as each rank (OMP_NUM_THREADS=1): the same kernels, so the same float sums
    try:
        with pytest.raises(KeyboardInterrupt):
            train(single, progress=False)
    finally:
        torch.set_num_threads(threads)  # the rest of the suite runs on both cores again
    assert len((tmp_path / "single" / "metrics.csv").read_text().splitlines()) == 3  # epochs 1, 2
    torchrun(cache, tmp_path / "single", epochs=3)  # the same recipe: resumes at epoch 3 on 2 ranks
    a = load_file(str(tmp_path / "ddp" / "last" / "head.safetensors"))
    b = load_file(str(tmp_path / "single" / "last" / "head.safetensors"))
    assert set(a) == set(b)
    for k in a:
        torch.testing.assert_close(a[k], b[k], atol=1e-5, rtol=0, msg=f"{k} differs")
    for run in ("ddp", "single"):
        rows = (tmp_path / run / "metrics.csv").read_text().splitlines()
        assert len(rows) == 4  # header + epochs 1..3, written once each (rank 0 alone)
    assert json.loads((tmp_path / "ddp" / "train_config.json").read_text())["task_partitions"] == 2

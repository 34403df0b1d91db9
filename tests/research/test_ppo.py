"""research.ppo, the RL grids' PPO runner: every reward mode, resumption, settings files (tiny settings)."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import pytest
import torch

from research import ppo
from rewarding_dino_gym.common import defaults
from rewarding_dino_gym.hub.registry import shipped_or_path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "research" / "results"


def csv_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("task, mode", [("window-close-v3", m) for m in ("sparse", "dense", "shaped",
                                                                        "shaped-analytic")]
                         + [("pick-cube", "dense"), ("pick-cube", "shaped-analytic")])
def test_train_ppo_every_mode(task, mode, tmp_path, tiny_weights):
    args = ppo.Args(task=task, mode=mode, steps=128, eval_freq=64, eval_episodes=1, n_steps=64,
                    batch_size=32, out=tmp_path, weights=str(tiny_weights) if mode == "shaped" else None)
    rows = ppo.train(args)
    assert [r["steps"] for r in rows] == [64, 128]
    assert all(0.0 <= r["solved_fraction"] <= 1.0 for r in rows)
    assert list(tmp_path.glob("*.csv")) and list((tmp_path / "tb").iterdir())


def test_train_ppo_resumes_where_it_stopped_and_refuses_other_settings(tmp_path):
    kw = dict(task="window-close-v3", mode="shaped-analytic", eval_freq=64, eval_episodes=1, n_steps=64,
              batch_size=32, n_envs=2, out=tmp_path)
    first = ppo.train(ppo.Args(steps=128, **kw))
    assert [r["steps"] for r in first] == [64, 128]
    run = ppo.Args(steps=128, **kw).run
    assert (tmp_path / "checkpoints" / f"{run}.zip").is_file()
    diag_rows = (tmp_path / f"{run}_diagnostics.csv").read_text().splitlines()
    assert diag_rows[0].startswith("steps,") and len(diag_rows) == 3  # header + one row per rollout of 64
    with open(tmp_path / f"{run}_diagnostics.csv", "a") as f:  # a rollout after the checkpoint, lost with its process
        f.write("160" + diag_rows[-1][diag_rows[-1].index(","):] + "\n")
    threads = torch.get_num_threads()
    rows = ppo.train(ppo.Args(steps=192, threads=1, **kw))  # more steps continue, on any thread count
    assert torch.get_num_threads() == threads  # the caller's count back
    assert "; threads 1;" in json.loads((tmp_path / f"{run}.json").read_text())["cpu"]  # what it last ran with
    assert [r["steps"] for r in rows] == [64, 128, 192]
    assert [int(r["steps"]) for r in csv_rows(tmp_path / f"{run}.csv")] == [64, 128, 192]
    diag = (tmp_path / f"{run}_diagnostics.csv").read_text().splitlines()
    assert diag[:3] == diag_rows and len(diag) == 4  # appended, not rewritten; the lost rollout's row is gone
    steps = [int(r["steps"]) for r in csv_rows(tmp_path / f"{run}_diagnostics.csv")]
    assert steps == sorted(set(steps)) and 160 not in steps
    with pytest.raises(ValueError, match="settings differ"):
        ppo.train(ppo.Args(steps=256, **{**kw, "batch_size": 16}))
    with pytest.raises(ValueError, match="--threads -1"):
        ppo.train(ppo.Args(steps=256, threads=-1, **kw))
    fresh = ppo.train(ppo.Args(steps=64, resume=False, **kw))  # --resume false starts over
    assert [r["steps"] for r in fresh] == [64]


def test_a_run_reruns_from_its_settings_file_alone_and_repeats_its_csv(tmp_path):
    """The settings a run writes are enough to run it again (one command); on one machine the CSV repeats but for
    its wall-clock seconds, and the settings record the CPU (other CPU kinds may diverge: seeds are the unit)."""
    first = ppo.Args(task="window-close-v3", mode="sparse", steps=128, eval_freq=64, eval_episodes=1, n_steps=64,
                     batch_size=32, out=tmp_path / "a")
    ppo.train(first)
    settings = tmp_path / "a" / f"{first.run}.json"
    recorded = json.loads(settings.read_text())
    assert recorded["steps"] == 128 and recorded["cpu"].startswith("CPU kind: ") and "out" not in recorded
    again = ppo.parse(["--settings", str(settings), "--out", str(tmp_path / "b")])
    assert again == ppo.Args(**{**dataclasses.asdict(first), "out": tmp_path / "b"})
    ppo.train(again)
    rows = [[{k: v for k, v in r.items() if k != "seconds"} for r in csv_rows(tmp_path / d / f"{first.run}.csv")]
            for d in ("a", "b")]
    assert rows[0] == rows[1] and len(rows[0]) == 2
    with pytest.raises(SystemExit):
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps({**recorded, "learning_rate": 1.0}))
        ppo.parse(["--settings", str(bad)])


def test_a_committed_grid_run_reruns_from_its_settings_file_alone():
    """``python -m research.ppo --settings research/results/<grid>/<run>.json``: the head by its registry name, and
    the step cap of the grid file beside runs whose settings predate recording it."""
    committed = RESULTS / "rl-grid" / "window-close-v3_shaped_s2_x10.json"
    assert "steps" not in json.loads(committed.read_text())
    grid_run = ppo.parse(["--settings", str(committed)])
    assert grid_run.mode == "shaped" and grid_run.n_envs == 8 and Path(grid_run.weights).is_dir()
    assert grid_run.steps == json.loads((RESULTS / "rl-grid" / "grid.json").read_text())["ppo"]["steps"] == 150_000
    assert ppo.parse(["--settings", str(committed), "--steps", "64"]).steps == 64  # a flag beside it still wins
    s345 = RESULTS / "rl-grid-s345" / "window-close-v3_dense_s3.json"  # records its own steps and CPU
    assert ppo.parse(["--settings", str(s345)]).steps == json.loads(s345.read_text())["steps"]


def committed_settings() -> list[Path]:
    return sorted(f for f in RESULTS.rglob("*.json") if {"mode", "n_steps"} <= set(json.loads(f.read_text())))


def test_every_committed_settings_file_parses():
    """Every run's settings in research/results are flags this runner accepts (history is not rewritten)."""
    files = [f for f in committed_settings() if not json.loads(f.read_text()).get("task_file")]
    assert len(files) > 100
    for f in files:
        assert ppo.parse(["--settings", str(f)]).run == f.stem, f


def test_the_robosuite_run_settings_parse():
    settings = [f for f in committed_settings() if json.loads(f.read_text()).get("task_file")]
    assert [f.name for f in settings] == ["robosuite-lift_shaped_s0_x10.json"]
    task_file = json.loads(settings[0].read_text())["task_file"]
    assert (ROOT / task_file).is_file()  # the task file it names is still where it says (examples/robosuite/)
    assert ppo.parse(["--settings", str(settings[0])]).run == settings[0].stem


def test_train_ppo_resumes_a_run_whose_settings_name_the_shipped_head(tmp_path):
    name = "rdino-surrogate-v2-s16d4-64m02-24task"
    path = shipped_or_path(name)
    assert Path(path).is_dir() and shipped_or_path("runs/my-head") == "runs/my-head"
    a = ppo.Args(task="window-close-v3", mode="shaped", steps=128, weights=path, out=tmp_path)
    ckpt, csv_path, args_path = tmp_path / "ckpt.zip", tmp_path / "run.csv", tmp_path / "run.json"
    ckpt.write_bytes(b"")
    csv_path.write_text("task,mode,seed,scale,steps,solved_fraction,seconds\nwindow-close-v3,shaped,0,10,64,0.0,1\n")
    saved = {k: v for k, v in dataclasses.asdict(a).items() if k not in ("steps", "out", "resume")}
    args_path.write_text(json.dumps({**saved, "weights": name}))  # as a committed partial run names its head
    assert [r["steps"] for r in ppo._resume_state(a, csv_path, ckpt, args_path)] == [64]
    args_path.write_text(json.dumps({**saved, "weights": "rdino-surrogate-v2-s16-64-24task"}))  # another head
    with pytest.raises(ValueError, match="settings differ"):
        ppo._resume_state(a, csv_path, ckpt, args_path)


def test_the_runner_shapes_with_the_library_defaults():
    assert ppo.Args().scale == defaults.DEFAULT_SCALE

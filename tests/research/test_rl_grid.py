"""research.rl_grid: the grid runs in parts and resumes, checks its head, and saves/restores partial runs."""

from __future__ import annotations

import csv
import json
import sys
import zipfile
from pathlib import Path

import pytest

from research import rl_grid

ROOT = Path(__file__).resolve().parents[2]
GRID = ROOT / "research" / "results" / "rl-grid" / "grid.json"


def csv_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_rl_grid_runs_in_parts_and_checks_its_head(tmp_path):
    grid = json.loads(GRID.read_text())
    assert rl_grid.GRID == GRID  # the default grid file is the committed one
    order = rl_grid.runs(grid, ["sparse", "dense"])
    assert len(order) == 8 * 3 * 2 and {r["seed"] for r in order[:16]} == {0}  # seed-major: every task first
    assert rl_grid.runs(grid, ["sparse", "dense"], [2, 1]) == order[16:]  # a subset keeps the grid's order
    with pytest.raises(ValueError, match=r"seeds \[7\] are not in the grid's \[0, 1, 2\]"):
        rl_grid.runs(grid, ["sparse"], [7])
    # one seed split by task between two processes: the halves are the seed's runs, in order, each once
    first, second = grid["tasks"][:4], grid["tasks"][4:]
    halves = [rl_grid.runs(grid, ["sparse", "dense"], [2], half) for half in (second, first)]
    assert sorted(halves[0] + halves[1], key=order.index) == order[32:]
    assert all(r["task"] in second for r in halves[0]) and halves[0] == sorted(halves[0], key=order.index)
    with pytest.raises(ValueError, match=r"tasks \['pick-cube'\] are not in the grid's"):
        rl_grid.runs(grid, ["sparse"], None, ["pick-cube"])
    (tmp_path / "unfixed.json").write_text(json.dumps({**grid, "heads": {"shaped": None}}))
    with pytest.raises(ValueError, match="fixes no head"):
        rl_grid.run_grid(tmp_path / "unfixed.json", ["shaped"], tmp_path, tmp_path)
    lines, ok = rl_grid.head_table(ROOT / "weights" / "rdino-surrogate-v2-s16-64-24task" / "report.json",
                                   grid["tasks"])
    assert not ok and any(line.startswith("| door-open-v3 |") and line.endswith("| no |") for line in lines)
    # the grid's head meets the criteria only with door-open's tau exempted (its state-only ceiling is ~0.3)
    head = Path(rl_grid.head_path(grid["heads"]["shaped"])) / "report.json"
    assert not rl_grid.head_table(head, grid["tasks"])[1]
    lines, ok = rl_grid.head_table(head, grid["tasks"], grid["tau_exempt"])
    assert ok and list(grid["tau_exempt"]) == ["door-open-v3"]
    assert Path(rl_grid.head_path("rdino-surrogate-v2-s16-64-24task")).is_dir()  # a shipped head by name
    assert rl_grid.head_path("runs/my-head") == "runs/my-head" and rl_grid.head_path(None) is None
    tiny = {**grid, "tasks": ["window-close-v3"], "seeds": [0], "modes": ["sparse"],
            "ppo": {**grid["ppo"], "steps": 64, "eval_freq": 64, "eval_episodes": 1, "n_steps": 32, "n_envs": 2}}
    (tmp_path / "grid.json").write_text(json.dumps(tiny))
    rl_grid.run_grid(tmp_path / "grid.json", ["sparse"], tmp_path / "out", tmp_path / "results")
    copied = tmp_path / "results" / "window-close-v3_sparse_s0.csv"
    assert copied.is_file() and rl_grid.finished(copied, 64)
    mtime = copied.stat().st_mtime
    rl_grid.run_grid(tmp_path / "grid.json", ["sparse"], tmp_path / "out2", tmp_path / "results")  # skipped
    assert copied.stat().st_mtime == mtime and not (tmp_path / "out2").exists()
    # a run cut off mid-way continues on another machine from its committed checkpoint
    longer = {**tiny, "ppo": {**tiny["ppo"], "steps": 128}}
    (tmp_path / "grid.json").write_text(json.dumps(longer))
    assert (tmp_path / "results" / "checkpoints" / "window-close-v3_sparse_s0.zip").is_file()
    rl_grid.run_grid(tmp_path / "grid.json", ["sparse"], tmp_path / "fresh", tmp_path / "results")
    assert [int(r["steps"]) for r in csv_rows(copied)] == [64, 128]  # resumed at 64, not restarted


def test_rl_grid_save_partial_names_the_head_as_the_grid_does(tmp_path, monkeypatch):
    grid = json.loads(GRID.read_text())
    run = "window-close-v3_shaped_s0_x10"
    (tmp_path / "out").mkdir()
    in_flight = {"task": "window-close-v3", "mode": "shaped", "weights": "/some/machine/weights/head"}
    (tmp_path / "out" / f"{run}.json").write_text(json.dumps(in_flight))
    (tmp_path / "out" / f"{run}.csv").write_text("task,steps\nwindow-close-v3,25000\n")
    monkeypatch.setattr(sys, "argv", ["rl_grid", "--save-partial", run, "--out", str(tmp_path / "out"),
                                      "--results", str(tmp_path / "results")])
    rl_grid.main()
    saved = json.loads((tmp_path / "results" / f"{run}.json").read_text())
    assert saved["weights"] == grid["heads"]["shaped"]  # a registry name, not this machine's path
    assert (tmp_path / "results" / f"{run}.csv").is_file()
    # and back onto a fresh machine's --out, for a checkout whose rl_grid.py cannot restore it itself
    (tmp_path / "out" / "checkpoints").mkdir()
    with zipfile.ZipFile(tmp_path / "out" / "checkpoints" / f"{run}.zip", "w") as z:  # an SB3 zip's "data" entry
        z.writestr("data", json.dumps({"tensorboard_log": str(tmp_path / "runs" / "rl-grid" / "tb")}))
    rl_grid.save_partial(run, tmp_path / "out", tmp_path / "results")
    committed = (tmp_path / "results" / "checkpoints" / f"{run}.zip").read_bytes()
    with zipfile.ZipFile(tmp_path / "results" / "checkpoints" / f"{run}.zip") as z:
        assert json.loads(z.read("data"))["tensorboard_log"] == "runs/rl-grid/tb"  # no machine's path committed
    monkeypatch.setattr(sys, "argv", ["rl_grid", "--restore-partial", run, "--out", str(tmp_path / "fresh"),
                                      "--results", str(tmp_path / "results")])
    rl_grid.main()
    assert (tmp_path / "fresh" / "checkpoints" / f"{run}.zip").read_bytes() == committed
    assert (tmp_path / "fresh" / f"{run}.csv").read_text() == (tmp_path / "out" / f"{run}.csv").read_text()


def test_rl_grid_sweeps_the_shaping_scale_over_shaped_modes_only(tmp_path):
    grid = {**json.loads(GRID.read_text()), "modes": ["sparse", "shaped-analytic"], "scales": [1, 30],
            "tasks": ["window-close-v3"], "seeds": [0, 1]}
    order = rl_grid.runs(grid, ["sparse", "shaped-analytic"])
    assert order == [{"task": "window-close-v3", "mode": "sparse", "seed": 0},
                     {"task": "window-close-v3", "mode": "shaped-analytic", "seed": 0, "scale": 1.0},
                     {"task": "window-close-v3", "mode": "shaped-analytic", "seed": 0, "scale": 30.0},
                     {"task": "window-close-v3", "mode": "sparse", "seed": 1},
                     {"task": "window-close-v3", "mode": "shaped-analytic", "seed": 1, "scale": 1.0},
                     {"task": "window-close-v3", "mode": "shaped-analytic", "seed": 1, "scale": 30.0}]
    assert "scale" not in rl_grid.runs(json.loads(GRID.read_text()), ["shaped"])[0]  # no sweep: ppo's scale
    for bad in ([], [1, 1], [0, 3]):
        with pytest.raises(ValueError, match="distinct positive"):
            rl_grid.runs({**grid, "scales": bad}, ["shaped-analytic"])
    with pytest.raises(ValueError, match="keep one"):
        rl_grid.runs({**grid, "ppo": {**grid["ppo"], "scale": 10}}, ["shaped-analytic"])
    # each scale is its own run, named by it, through the same runner
    tiny = {**grid, "modes": ["shaped-analytic"], "seeds": [0],
            "ppo": {**grid["ppo"], "steps": 32, "eval_freq": 32, "eval_episodes": 1, "n_steps": 16, "n_envs": 2,
                    "vector_strategy": "sync"}}
    (tmp_path / "grid.json").write_text(json.dumps(tiny))
    rl_grid.run_grid(tmp_path / "grid.json", ["shaped-analytic"], tmp_path / "out", tmp_path / "results")
    for x in (1, 30):
        rows = csv_rows(tmp_path / "results" / f"window-close-v3_shaped-analytic_s0_x{x}.csv")
        assert [float(r["scale"]) for r in rows] == [float(x)]


def test_committed_checkpoints_name_no_machines_path(tmp_path):
    """A run made with an absolute --out records that path in its SB3 checkpoint; the copy in the results folder
    names it from runs/ on, and still loads."""
    from stable_baselines3 import PPO

    from rewarding_dino_gym.hub.publish import absolute_paths

    grid = {**json.loads(GRID.read_text()), "tasks": ["window-close-v3"], "seeds": [0], "modes": ["sparse"]}
    grid["ppo"] = {**grid["ppo"], "steps": 32, "eval_freq": 32, "eval_episodes": 1, "n_steps": 16, "n_envs": 2}
    (tmp_path / "grid.json").write_text(json.dumps(grid))
    out = (tmp_path / "runs" / "grid").resolve()  # absolute, as a worktree's --out often is
    rl_grid.run_grid(tmp_path / "grid.json", ["sparse"], out, tmp_path / "results")
    kept = tmp_path / "results" / "checkpoints" / "window-close-v3_sparse_s0.zip"
    import zipfile

    assert json.loads(zipfile.ZipFile(out / "checkpoints" / kept.name).read("data"))["tensorboard_log"] == str(
        out / "tb")
    data = json.loads(zipfile.ZipFile(kept).read("data"))
    assert data["tensorboard_log"] == "runs/grid/tb" and absolute_paths(data) == []
    assert PPO.load(kept, device="cpu").num_timesteps == 32
    assert not rl_grid.relative_tensorboard_log(kept)  # already relative: left as it is

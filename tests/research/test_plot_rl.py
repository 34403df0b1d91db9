"""research.plot_rl: runs solved per mode and task, grid against grid, shaping diagnostics; the committed tables."""

from __future__ import annotations

import json
from pathlib import Path

from research import plot_rl

ROOT = Path(__file__).resolve().parents[2]


def test_plot_rl(tmp_path):
    for mode, seed, solved in (("dense", 0, [0.2, 1.0]), ("dense", 1, [0.0, 0.5]), ("sparse", 0, [0.0, 0.0])):
        lines = ["task,mode,seed,scale,steps,solved_fraction,seconds"]
        lines += [f"t,{mode},{seed},1.0,{50_000 * (k + 1)},{s},1" for k, s in enumerate(solved)]
        (tmp_path / f"{mode}{seed}.csv").write_text("\n".join(lines) + "\n")
    runs = plot_rl.load_runs(tmp_path)
    table = "\n".join(plot_rl.summary(runs))
    assert "| dense | 2 | 1/2 | t s0 100k | 1 at 100k |" in table and "| sparse | 1 | 0/1 | - | 1 at 100k |" in table
    per_task = "\n".join(plot_rl.per_task_table(runs))
    assert "| t | s0: 100k, s1: - (100k) | s0: - (100k) |" in per_task
    other = {"dense": [runs["dense"][0]] * 3}  # another grid: 3 dense runs, all solved; no sparse run
    both = "\n".join(plot_rl.comparison_table({"here": runs, "there": other}))
    assert "| t | dense | 1/2 | 3/3 |" in both and "| t | sparse | 0/1 | not run |" in both
    # Wilson intervals: 1 of 2 is [0.09, 0.91] and 3 of 3 is [0.44, 1.00], never a single point
    assert "| **all** | dense | **1/2** [0.09, 0.91] | **3/3** [0.44, 1.00] |" in both
    out = plot_rl.plot(runs, tmp_path / "rl.png", "test")
    assert out.stat().st_size > 10_000
    diag = ["steps,states,phi_mean,phi_std,phi_spearman,shaping_mean,env_reward_mean,success_rate"]
    diag += [f"{2048 * (k + 1)},2048,{0.1 * k},0.2,{0.5 - 0.1 * k},0.0,1.0,{0.1 * k}" for k in range(5)]
    (tmp_path / "t_shaped_s0_x10_diagnostics.csv").write_text("\n".join(diag) + "\n")
    assert set(plot_rl.load_runs(tmp_path)) == {"dense", "sparse"}  # diagnostics CSVs are not runs
    figure = plot_rl.plot_diagnostics(tmp_path / "t_shaped_s0_x10_diagnostics.csv", tmp_path / "d.png", "t")
    assert figure.stat().st_size > 10_000
    # a learned run's head trained on the surrogate encoder is labelled so; its settings name the head
    (tmp_path / "t_shaped_s0_x10.csv").write_text("task,mode,seed,scale,steps,solved_fraction,seconds\n"
                                                 "t,shaped,0,10.0,50000,1.0,1\n")
    (tmp_path / "t_shaped_s0_x10.json").write_text(json.dumps({"weights": "rdino-surrogate-v2-s16-64-24task"}))
    assert set(plot_rl.load_runs(tmp_path)) == {"dense", "sparse", "shaped x10, surrogate encoder"}
    (tmp_path / "t_shaped_s0_x10.json").write_text(json.dumps({"weights": None}))
    assert "shaped x10" in plot_rl.load_runs(tmp_path)
    # every learned run's diagnostics beside its outcome: per-episode Spearman 0.5 ... 0.1, mean phi 0 ... 0.4
    diag = plot_rl.learned_diagnostics(tmp_path)
    assert list(diag) == ["t"] and diag["t"][0]["solved_at"] == 50_000
    table = "\n".join(plot_rl.diagnostics_table(diag, last=2))
    assert "| t | 0 | 5 | 0.30 / 0.15 | 0.35 | 1.00 | 100% | 50k |" in table
    assert plot_rl.plot_learned_diagnostics(diag, tmp_path / "ld.png").stat().st_size > 10_000


def test_the_rl_grid_tables_in_the_readmes_are_the_committed_csvs():
    """The grid's README, and every page of the docs (README.md, docs/) that publishes its per-task table, hold the
    tables the CSVs give."""
    runs = plot_rl.load_runs(ROOT / "research" / "results" / "rl-grid")
    tables = plot_rl.summary(runs) + plot_rl.per_task_table(runs)
    header = plot_rl.per_task_table(runs)[0]  # names the grid's modes: no other result's table has it
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    published = [p for p in pages if p.is_file() and header in p.read_text()]
    assert published, f"no page of README.md or docs/ publishes the RL grid's table ({header})"
    for doc in (ROOT / "research" / "results" / "rl-grid" / "README.md", *published):
        text = doc.read_text()
        missing = [line for line in tables if line not in text]
        assert not missing, (f"{doc} is stale; regenerate with python -m research.plot_rl "
                             f"research/results/rl-grid --per-task: {missing[:2]}")


def test_the_other_results_tables_are_their_committed_csvs():
    """Each results folder's README holds the summary its README command prints from the CSVs beside it."""
    results = ROOT / "research" / "results"
    for folder in ("window-close-v3", "window-close-v3-8envs", "pick-cube/ppo"):
        readme = results / folder.split("/")[0] / "README.md"
        missing = [line for line in plot_rl.summary(plot_rl.load_runs(results / folder))
                   if line not in readme.read_text()]
        assert not missing, f"{readme} is stale: {missing[:2]}"


def test_ci95_is_the_wilson_interval_of_runs_solved():
    import numpy as np
    import pytest

    lo, hi = plot_rl.ci95(np.zeros(24))
    assert lo == 0.0 and hi == pytest.approx(0.1380, abs=1e-4)  # 0 of 24: z^2 / (n + z^2) at z = 1.96
    lo, hi = plot_rl.ci95(np.array([1.0] * 6 + [0.0] * 18 + [np.nan]))  # NaN: a run that has not got there
    assert (lo, hi) == pytest.approx((0.1200, 0.4490), abs=1e-4)  # centre 0.2845, half-width 0.1645
    with pytest.raises(ValueError, match="runs solved"):
        plot_rl.ci95(np.array([0.5, 1.0]))

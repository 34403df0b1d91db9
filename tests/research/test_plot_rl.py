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


def _write_run(folder: Path, name: str, task: str, mode: str, seed: int, solved: list[float]) -> None:
    lines = ["task,mode,seed,scale,steps,solved_fraction,seconds"]
    lines += [f"{task},{mode},{seed},10.0,{50_000 * (k + 1)},{s},1" for k, s in enumerate(solved)]
    (folder / f"{name}.csv").write_text("\n".join(lines) + "\n")


def test_runs_in_flight_are_neither_solved_nor_failed_and_the_goal_is_told_from_them(tmp_path):
    """A learned run stopped below the step cap, unsolved, is in flight: the comparison and the goal check leave it
    out of the counts (and their CIs), and the goal stays open while runs still to come could change it."""
    grid = {"ppo": {"steps": 100_000}, "seeds": [0, 1], "tasks": ["a", "b"]}
    (tmp_path / "grid.json").write_text(json.dumps(grid))
    for seed in (0, 1):
        _write_run(tmp_path, f"a_sparse_s{seed}", "a", "sparse", seed, [0.0, float(seed)])  # s1 solves at 100k
        _write_run(tmp_path, f"a_dense_s{seed}", "a", "dense", seed, [1.0])
        _write_run(tmp_path, f"b_sparse_s{seed}", "b", "sparse", seed, [0.0, 0.0])
        _write_run(tmp_path, f"b_dense_s{seed}", "b", "dense", seed, [0.0, 0.0])
    _write_run(tmp_path, "a_shaped_s0", "a", "shaped", 0, [1.0])  # solved at 50k
    _write_run(tmp_path, "a_shaped_s1", "a", "shaped", 1, [0.0])  # at 50k of 100k: in flight
    runs = plot_rl.load_runs(tmp_path)
    cap = plot_rl.grid_cap(tmp_path)
    assert cap == 100_000 and plot_rl.grid_cap(tmp_path / "nowhere") is None
    table = "\n".join(plot_rl.comparison_table({"here": runs}, {"here": cap}))
    assert "| a | shaped x10 | 1/1 + 1 in flight |" in table
    assert "| **all** | shaped x10 | **1/1** [0.21, 1.00] + 1 in flight |" in table  # Wilson 1 of 1, finished only
    assert "| a | shaped x10 | 1/2 |" in "\n".join(plot_rl.comparison_table({"here": runs}))  # no cap: all finished
    goal = plot_rl.goal_table(runs, grid)
    # a: sparse solved 1 of 2, so learned must solve 2; it has 1 and one run to come
    assert "| a | 1/2 | 2/2 | 1/1 + 1 in flight | all (2) | open (1 learned runs to come) |" in goal
    assert goal[-1] == "**goal: open**"
    _write_run(tmp_path, "a_shaped_s1", "a", "shaped", 1, [0.0, 0.0])  # now unsolved at the cap
    goal = plot_rl.goal_table(plot_rl.load_runs(tmp_path), grid)
    assert "| a | 1/2 | 2/2 | 1/2 | all (2) | missed |" in goal and goal[-1] == "**goal: missed**"
    # b: no reward solved it yet, so nothing is asked of learned there; overall, learned (1, with b's 2 runs to
    # come) can still reach dense (2)
    assert any(line.startswith("| b |") and "nothing: no reward solved it yet" in line for line in goal)
    assert "| **all** | 1/4 | 2/4 | 1/2 | at least dense (2) | open (2 learned runs to come) |" in goal
    _write_run(tmp_path, "a_shaped_s1", "a", "shaped", 1, [0.0, 1.0])
    for seed in (0, 1):
        _write_run(tmp_path, f"b_shaped_s{seed}", "b", "shaped", seed, [0.0, 0.0])
    goal = plot_rl.goal_table(plot_rl.load_runs(tmp_path), grid)
    assert "| a | 1/2 | 2/2 | 2/2 | all (2) | met |" in goal and "| b | 0/2 | 0/2 | 0/2 | - | nothing: no reward " \
        "solved it |" in goal and goal[-1] == "**goal: met**"


def test_write_block_replaces_only_what_is_between_the_markers(tmp_path):
    import pytest

    page = tmp_path / "README.md"
    page.write_text(f"# title\n\n{plot_rl.BEGIN}\nold table\n{plot_rl.END}\n\nafter\n")
    plot_rl.write_block(page, "| new |")
    assert page.read_text() == f"# title\n\n{plot_rl.BEGIN}\n| new |\n{plot_rl.END}\n\nafter\n"
    plot_rl.write_block(page, "| newer |")  # idempotent in shape: regenerating twice keeps one block
    assert page.read_text().count("| new") == 1 and "| newer |" in page.read_text()
    page.write_text("no markers\n")
    with pytest.raises(ValueError, match="needs one"):
        plot_rl.write_block(page, "x")


def test_the_seeds_3_5_grid_pages_hold_the_tables_its_committed_csvs_give():
    """The fresh-seeds grid's README and the docs' results page carry, between their markers, exactly the tables
    the README's command writes (this grid beside the first one and the old head's, the same-seed pairs, the goal,
    the learned runs' diagnostics); the old head's README carries its own grid's tables the same way."""
    results = ROOT / "research" / "results"
    s345, oldhead, first = results / "rl-grid-s345", results / "rl-grid-s345-oldhead", results / "rl-grid"
    text = plot_rl.tables(s345, compare=[first, oldhead], goal=True, diagnostics=True, same_seeds=True)
    finished = plot_rl.tables(s345, compare=[first, oldhead], goal=True, diagnostics=True, same_seeds=True,
                              finished_only=True)  # the docs page shows results, not runs still to be resumed
    assert "in flight" not in finished
    pages = {s345 / "README.md": text, ROOT / "docs" / "results" / "rl-grid.md": finished,
             oldhead / "README.md": plot_rl.tables(oldhead, per_task=True, compare=[s345, first])}
    for page, want in pages.items():
        block = page.read_text().split(plot_rl.BEGIN)[1].split(plot_rl.END)[0].strip("\n")
        assert block == want, f"{page} is stale; regenerate with the research.plot_rl command in its grid's README"


def test_same_seed_table_pairs_runs_by_task_mode_and_seed(tmp_path):
    """Two heads on the same seeds: each (task, mode, seed) the other grid also ran is one row; the totals count
    only seeds finished in both grids, and the discordant pairs give the exact McNemar p."""
    here, there = tmp_path / "here", tmp_path / "there"
    for folder in (here, there):
        folder.mkdir()
        (folder / "grid.json").write_text(json.dumps({"ppo": {"steps": 100_000}}))
    for seed in range(4):  # here solves seeds 0-3 at 50k; there solves only seed 0, at 100k
        _write_run(here, f"a_shaped_s{seed}", "a", "shaped", seed, [1.0])
        _write_run(there, f"a_shaped_s{seed}", "a", "shaped", seed, [0.0, float(seed == 0)])
    _write_run(here, "a_shaped_s4", "a", "shaped", 4, [0.0])  # in flight here: out of the totals
    _write_run(there, "a_shaped_s4", "a", "shaped", 4, [0.0, 0.0])
    _write_run(here, "a_dense_s0", "a", "dense", 0, [1.0])  # there has no dense run: not a row
    _write_run(there, "b_shaped_s0", "b", "shaped", 0, [1.0])  # here has no b run: not a row
    text = plot_rl.tables(here, compare=[there], same_seeds=True).split("| task | mode | seed |")[1]
    assert "| a | shaped x10 | s0 | 50k | 100k |" in text and "| a | shaped x10 | s1 | 50k | - (100k) |" in text
    assert "| a | shaped x10 | s4 | - (50k) in flight | - (100k) |" in text
    assert "dense" not in text and "| b |" not in text
    assert "| **all, finished in every grid** | shaped x10 | 4 seeds | **4/4** | **1/4** |" in text
    # 3 discordant pairs, all one way: p = 2 * 0.5**3 = 0.25
    assert "solved only in here: 3; only in there: 0; exact McNemar p = 0.25 |" in text
    assert "| task | mode | seed |" not in plot_rl.tables(here, compare=[there])  # only when asked

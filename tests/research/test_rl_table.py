"""research.rl_table: arms pooled over grids, medians that respect unsolved runs, the share of the oracle's gain."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from research import rl_table

FIELDS = ["task", "mode", "seed", "scale", "steps", "solved_fraction", "seconds"]


def write_run(folder: Path, task: str, mode: str, seed: int, solved_at: int | None, last: int = 150_000) -> None:
    """A research.ppo CSV: evaluations every 25k up to ``solved_at`` (10/10 there) or ``last``."""
    folder.mkdir(parents=True, exist_ok=True)
    stop = solved_at or last
    rows = [{"task": task, "mode": mode, "seed": seed, "scale": 10.0, "steps": s,
             "solved_fraction": 1.0 if s == solved_at else 0.3, "seconds": 1.0}
            for s in range(25_000, stop + 1, 25_000)]
    name = f"{task}_{mode}_s{seed}" + ("_x10" if mode.startswith("shaped") else "")
    with open(folder / f"{name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)


def grid(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "grid.json").write_text(json.dumps({"ppo": {"steps": 150_000}}))


@pytest.fixture
def results(tmp_path: Path) -> Path:
    a, b, o = tmp_path / "grid-a", tmp_path / "grid-b", tmp_path / "oracle"
    for f in (a, b, o):
        grid(f)
    # task "t": sparse solves seed 0 only; the oracle solves all 4; learned solves seeds 0 and 1 (of 4)
    for seed, folder in ((0, a), (1, a), (2, b), (3, b)):
        write_run(folder, "t", "sparse", seed, 50_000 if seed == 0 else None)
        write_run(folder, "t", "shaped", seed, 75_000 if seed in (0, 1) else None)
        write_run(o, "t", "shaped-analytic", seed, 25_000 * (seed + 1))
    write_run(b, "u", "sparse", 2, None)
    write_run(o, "u", "shaped-analytic", 2, None)
    write_run(b, "u", "shaped", 2, None, last=75_000)  # in flight: below the cap, unsolved
    return tmp_path


def arms(root: Path) -> list[rl_table.Arm]:
    return [rl_table.Arm("sparse", "sparse", (("grid-a", "sparse"), ("grid-b", "sparse"))),
            rl_table.Arm("oracle", "oracle", (("oracle", "shaped-analytic x10"),)),
            rl_table.Arm("learned", "learned", (("grid-a", "shaped x10"), ("grid-b", "shaped x10")))]


def test_arms_pool_their_grids_and_leave_runs_in_flight_out(results):
    got = {a.label: rl_table.outcomes(a, results) for a in arms(results)}
    assert sorted(got["sparse"]) == [("t", 0), ("t", 1), ("t", 2), ("t", 3), ("u", 2)]
    assert ("u", 2) not in got["learned"] and len(got["learned"]) == 4  # the run in flight counts nowhere
    text = rl_table.table(arms(results), ["t", "u"], results)
    row = next(line for line in text.splitlines() if line.startswith("| t |"))
    # sparse 1/4, median over [50k, never, never, never] is never: censored; the oracle solves at 25k..100k
    assert "1/4 [0.05, 0.70]; >150k" in row and "4/4 [0.51, 1.00]; 62.5k" in row and "2/4 [0.15, 0.85]; >150k" in row
    assert "| u | 0/1 [0.00, 0.79]; >150k | 0/1 [0.00, 0.79]; >150k | not run |" in text


def test_share_of_the_oracles_gain_is_paired_per_task_with_a_bootstrap_interval(results):
    text = rl_table.table(arms(results), ["t", "u"], results)
    line = next(line for line in text.splitlines() if line.startswith("| learned |"))
    # (L - S) / (O - S) = (2/4 - 1/4) / (4/4 - 1/4) = 1/3; task "u" has no oracle gain, so it is not averaged in
    assert "| learned | 4 | **+0.33** [" in line and "t: +0.33 (n=4)" in line and "u:" not in line
    lo, hi = (float(x) for x in line.split("**+0.33** [")[1].split("]")[0].split(", "))
    assert lo <= 1 / 3 <= hi and lo >= -1 / 3 - 1e-9 and hi <= 1.0 + 1e-9  # a resample's share lies in these bounds


def test_share_is_nan_without_an_oracle_gain_and_a_seed_counted_twice_is_refused(results):
    ones, zeros = np.ones(4), np.zeros(4)
    assert rl_table.share(ones, zeros, ones) == 1.0 and rl_table.share(zeros, zeros, ones) == 0.0
    assert np.isnan(rl_table.share(ones, ones, ones))
    twice = rl_table.Arm("sparse", "sparse", (("grid-a", "sparse"), ("grid-a", "sparse")))
    with pytest.raises(ValueError, match=r"\('t', 0\) is in two of its sources"):
        rl_table.outcomes(twice, results)
    with pytest.raises(ValueError, match="has no runs of mode 'dense'"):
        rl_table.outcomes(rl_table.Arm("dense", "dense", (("grid-a", "dense"),)), results)


def test_the_committed_table_file_names_one_sparse_and_one_oracle_arm_and_folders_that_exist():
    arms_, tasks, note = rl_table.read_table_file(rl_table.ROOT / "research" / "results" / "rl-table.json")
    assert len(tasks) == 8 and "surrogate encoder" in note
    assert all((rl_table.ROOT / folder).is_dir() for a in arms_ for folder, _ in a.sources)
    assert all("surrogate encoder" in a.label for a in arms_ if a.role == "learned")


def test_the_readme_and_the_results_page_hold_the_table_the_committed_csvs_give():
    arms_, tasks, _ = rl_table.read_table_file(rl_table.ROOT / "research" / "results" / "rl-table.json")
    want = rl_table.table(arms_, tasks)
    for page in (rl_table.ROOT / "README.md", rl_table.ROOT / "docs" / "results" / "rl-grid.md"):
        block = page.read_text().split(rl_table.BEGIN)[1].split(rl_table.END)[0].strip("\n")
        assert block == want, f"{page} is stale: python -m research.rl_table research/results/rl-table.json " \
                              "--markdown README.md docs/results/rl-grid.md"


def test_headline_pools_every_arm_and_names_the_tasks_the_oracle_helps_on(results):
    text = rl_table.table(arms(results), ["t", "u"], results)
    first = text.splitlines()[0]
    # sparse solves 1 of its 5 finished runs, the oracle 4 of 5 (u unsolved), learned 2 of 4 (u's run in flight)
    assert "sparse 1/5, oracle 4/5, learned 2/4" in first and "not DINOv3" in first
    assert "on 1 of the 2 tasks (t)" in first


def test_a_source_contributes_only_the_seeds_it_names(results):
    oracle_s01 = rl_table.Arm("oracle", "oracle", (("oracle", "shaped-analytic x10"),), ((0, 1),))
    assert sorted(rl_table.outcomes(oracle_s01, results)) == [("t", 0), ("t", 1)]
    spec = {"tasks": ["t"], "arms": [
        {"label": "sparse", "role": "sparse", "sources": [{"folder": "grid-a", "mode": "sparse"}]},
        {"label": "oracle", "role": "oracle", "sources": [{"folder": "oracle", "mode": "shaped-analytic x10",
                                                           "seeds": [0, 1]}]}]}
    (results / "table.json").write_text(json.dumps(spec))
    arms_, _, _ = rl_table.read_table_file(results / "table.json")
    assert arms_[1].seeds == ((0, 1),) and arms_[0].seeds == ((),)
    assert "(learned heads" not in rl_table.table(arms_, ["t"], results).splitlines()[0]  # no learned arm: no claim


def test_the_figure_draws_every_task_and_the_pooled_bars(results, tmp_path):
    from PIL import Image

    out = rl_table.figure(arms(results), ["t", "u"], tmp_path / "fig" / "table.png", results)
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] > 300 and len(set(im.convert("L").getdata())) > 10

"""The paper's RL figure at CPU scale: a fixed grid of PPO runs (tasks x rewards x seeds) from a grid file.

The grid file (``examples/results/rl-grid/grid.json``) fixes every setting before any result is seen: tasks,
seeds, reward modes, step cap, evaluation protocol, envs, the head of the learned runs. Each run is
``examples/train_ppo.py`` through the drop-in path (``gym.make_vec`` of the registered id). Runs go one after the
other; a finished run's CSVs and settings are copied into the results folder (commit them: ``runs/`` does not
travel), and a run found finished there is skipped, so the grid can be run in parts, on other machines, and
interrupted runs resume from their checkpoint in ``--out``.

  python examples/rl_grid.py --modes sparse dense          # the baselines
  python examples/rl_grid.py --modes shaped                 # the learned potential (the grid's head)
  python examples/plot_rl.py examples/results/rl-grid --out examples/results/rl-grid/rl.png
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import shutil
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent
GRID = ROOT / "results" / "rl-grid" / "grid.json"


def load_train_ppo() -> Any:
    spec = importlib.util.spec_from_file_location("train_ppo", ROOT / "train_ppo.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["train_ppo"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def runs(grid: dict, modes: list[str]) -> list[dict]:
    """The grid's runs in its fixed order: seed-major, so a partial grid covers every task."""
    return [{"task": t, "mode": m, "seed": s} for s in grid["seeds"] for t in grid["tasks"] for m in grid["modes"]
            if m in modes]


def finished(path: Path, steps: int) -> bool:
    """A run's evaluation CSV shows it solved (10/10) or at the step cap."""
    if not path.is_file():
        return False
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return bool(rows) and (float(rows[-1]["solved_fraction"]) >= 1.0 or int(rows[-1]["steps"]) >= steps)


def run_grid(grid_path: Path, modes: list[str], out: Path, results: Path) -> None:
    grid = json.loads(grid_path.read_text())
    unknown = sorted(set(modes) - set(grid["modes"]))
    if unknown:
        raise ValueError(f"modes {unknown} are not in the grid's {grid['modes']}")
    unfixed = [m for m in modes if m in grid["heads"] and not grid["heads"][m]]
    if unfixed:
        raise ValueError(f"the grid fixes no head for modes {unfixed} yet ({grid_path}: heads): fix it there, "
                         "before the first such run, by the criteria in heads_note")
    ppo = load_train_ppo()
    todo = runs(grid, modes)
    for k, r in enumerate(todo):
        a = ppo.Args(**r, **grid["ppo"], weights=grid["heads"].get(r["mode"]), out=out)
        if finished(results / f"{a.run}.csv", a.steps):
            print(f"[{k + 1}/{len(todo)}] {a.run}: finished in {results}", flush=True)
            continue
        print(f"[{k + 1}/{len(todo)}] {a.run}", flush=True)
        ppo.train(a)
        results.mkdir(parents=True, exist_ok=True)
        for name in (f"{a.run}.csv", f"{a.run}.json", f"{a.run}_diagnostics.csv"):
            if (out / name).is_file():
                shutil.copy2(out / name, results / name)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grid", type=Path, default=GRID)
    p.add_argument("--modes", nargs="+", required=True, help="which of the grid's reward modes to run")
    p.add_argument("--out", type=Path, default=Path("runs/rl-grid"), help="checkpoints, TensorBoard, live CSVs")
    p.add_argument("--results", type=Path, default=None, help="where finished runs are copied (default: the "
                   "grid file's folder)")
    a = p.parse_args()
    run_grid(a.grid, a.modes, a.out, a.results or a.grid.parent)


if __name__ == "__main__":
    main()

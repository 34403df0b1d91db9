"""The paper's RL figure at CPU scale: a fixed grid of PPO runs (tasks x rewards x seeds) from a grid file.

The grid file (``research/results/rl-grid/grid.json``) fixes every setting before any result is seen: tasks,
seeds, reward modes, step cap, evaluation protocol, envs, the head of the learned runs. Each run is
:func:`research.ppo.train` through the drop-in path (``gym.make_vec`` of the registered id). Runs go one after the
other; a finished run's CSVs and settings are copied into the results folder (commit them: ``runs/`` does not
travel), and a run found finished there is skipped, so the grid can be run in parts, on other machines, and
interrupted runs resume from their checkpoint in ``--out``.

  python -m research.rl_grid --modes sparse dense          # the baselines
  python -m research.rl_grid --modes shaped                 # the learned potential (the grid's head)
  python -m research.rl_grid --modes shaped --seeds 0 --threads 1 &   # or two processes, one thread each
  python -m research.rl_grid --modes shaped --seeds 1 2 --threads 1
  python -m research.rl_grid --modes shaped --seeds 2 --tasks door-open-v3 window-open-v3 --threads 1  # a seed in parts
  python -m research.plot_rl research/results/rl-grid --out research/results/rl-grid/rl.png
  python -m research.rl_grid --check-head weights/NAME   # the head's table on the grid's tasks, and the criteria
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import zipfile
from pathlib import Path

from research import plot_rl, ppo
from research.head_criteria import MIN_TAU_RANDOM, verdict

GRID = Path(__file__).resolve().parent / "results" / "rl-grid" / "grid.json"


def check_in_grid(grid: dict, key: str, chosen: list | None) -> None:
    """Refuse a choice of seeds, tasks or modes that the grid file does not hold, naming them and the grid's own."""
    unknown = sorted(set(chosen or []) - set(grid[key]))
    if unknown:
        raise ValueError(f"{key} {unknown} are not in the grid's {grid[key]}")


def runs(grid: dict, modes: list[str], seeds: list[int] | None = None, tasks: list[str] | None = None) -> list[dict]:
    """The grid's runs in its fixed order: seed-major, so a partial grid covers every task. ``seeds`` and ``tasks``
    keep only those of the grid's seeds and tasks (two processes, one per core, each take their own; ``tasks``
    splits the last seed's runs when the other process has none left).

    A grid with ``"scales": [...]`` (a sweep of the shaping scale) runs each shaped mode once per scale, the
    scales innermost; sparse and dense runs have no scale and run once. Without it every run takes
    ``ppo.scale`` (the library default where the grid names none)."""
    check_in_grid(grid, "seeds", seeds)
    check_in_grid(grid, "tasks", tasks)
    scales = grid_scales(grid)
    return [{"task": t, "mode": m, "seed": s, **({} if x is None else {"scale": x})}
            for s in grid["seeds"] for t in grid["tasks"] for m in grid["modes"]
            for x in (scales if m.startswith("shaped") else [None])
            if m in modes and (seeds is None or s in seeds) and (tasks is None or t in tasks)]


def grid_scales(grid: dict) -> list[float | None]:
    """The grid's shaping scales: its ``scales`` list, or ``[None]`` (``ppo.scale`` or the default) without one."""
    if "scales" not in grid:
        return [None]
    if "scale" in grid["ppo"]:
        raise ValueError(f"the grid gives both scales {grid['scales']} and ppo.scale {grid['ppo']['scale']}: "
                         "keep one")
    scales = [float(x) for x in grid["scales"]]
    if not scales or any(x <= 0 for x in scales) or len(set(scales)) != len(scales):
        raise ValueError(f"scales {grid['scales']} must be distinct positive numbers")
    return scales


def head_path(head: str | None) -> str | None:
    """A grid's head: a shipped head's registry name (``rdino weights list``) or a model directory."""
    from rewarding_dino_gym.hub.registry import shipped_or_path

    return shipped_or_path(head)


def finished(path: Path, steps: int) -> bool:
    """A run's evaluation CSV shows it solved (10/10) or at the step cap."""
    return path.is_file() and plot_rl.is_finished(plot_rl.read_rows(path), steps)


def run_grid(grid_path: Path, modes: list[str], out: Path, results: Path, seeds: list[int] | None = None,
             threads: int = 0, tasks: list[str] | None = None) -> None:
    grid = json.loads(grid_path.read_text())
    check_in_grid(grid, "modes", modes)
    unfixed = [m for m in modes if m in grid["heads"] and not grid["heads"][m]]
    if unfixed:
        raise ValueError(f"the grid fixes no head for modes {unfixed} yet ({grid_path}: heads): fix it there, "
                         "before the first such run, by the criteria in heads_note")
    todo = runs(grid, modes, seeds, tasks)
    for k, r in enumerate(todo):
        a = ppo.Args(**r, **grid["ppo"], weights=head_path(grid["heads"].get(r["mode"])), out=out, threads=threads)
        if finished(results / f"{a.run}.csv", a.steps):
            print(f"[{k + 1}/{len(todo)}] {a.run}: finished in {results}", flush=True)
            continue
        print(f"[{k + 1}/{len(todo)}] {a.run}", flush=True)
        restore_partial(a.run, results, out)
        ppo.train(a)
        record_head(out / f"{a.run}.json", grid["heads"].get(r["mode"]))
        save_partial(a.run, out, results)


def record_head(settings: Path, head: str | None) -> None:
    """A run's settings name its head as the grid does (a registry name), not by this machine's absolute path."""
    if head is None or not settings.is_file():
        return
    s = json.loads(settings.read_text())
    s["weights"] = head
    settings.write_text(json.dumps(s, indent=1))


def run_files(run: str) -> list[str]:
    return [f"{run}.csv", f"{run}.json", f"{run}_diagnostics.csv", f"checkpoints/{run}.zip"]


def save_partial(run: str, out: Path, results: Path) -> list[Path]:
    """Copy a run's CSVs, settings and last checkpoint (an SB3 zip, ~0.2 MB) from ``out`` to ``results``: done
    after every run, and by hand (``--save-partial``) before a session ends with a run in flight."""
    copied = []
    for name in run_files(run):
        if (out / name).is_file():
            (results / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(out / name, results / name)
            if name.endswith(".zip"):
                relative_tensorboard_log(results / name)
            copied.append(results / name)
    return copied


def relative_tensorboard_log(checkpoint: Path) -> bool:
    """Make the TensorBoard folder an SB3 checkpoint records (its ``data`` entry) relative, from its ``runs``
    folder on (``/work/runs/rl-oracle/tb`` -> ``runs/rl-oracle/tb``), so a committed checkpoint names no machine's
    path (a run made with an absolute ``--out``). Rewritten beside and renamed over; returns whether it changed."""
    with zipfile.ZipFile(checkpoint) as z:
        entries = {i: z.read(i) for i in z.infolist()}
    data_info = next(i for i in entries if i.filename == "data")
    data = json.loads(entries[data_info])
    log = data.get("tensorboard_log")
    if not isinstance(log, str) or not Path(log).is_absolute():
        return False
    parts = Path(log).parts
    data["tensorboard_log"] = str(Path(*parts[parts.index("runs"):]) if "runs" in parts else Path(*parts[-2:]))
    entries[data_info] = json.dumps(data, indent=4).encode()
    tmp = checkpoint.with_name(checkpoint.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for info, blob in entries.items():
            z.writestr(info, blob)
    tmp.replace(checkpoint)
    return True


def restore_partial(run: str, results: Path, out: Path) -> None:
    """On a fresh machine (nothing in ``out``), put a committed partial run back so that research.ppo resumes
    it."""
    if (out / "checkpoints" / f"{run}.zip").is_file() or not (results / "checkpoints" / f"{run}.zip").is_file():
        return
    for name in run_files(run):
        if (results / name).is_file():
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(results / name, out / name)


def head_table(report_path: Path, tasks: list[str], tau_exempt: dict[str, str] | None = None
               ) -> tuple[list[str], bool]:
    """Markdown rows of a head's evaluation report on ``tasks`` and whether it meets the grid's criteria.

    ``tau_exempt`` (the grid file's ``tau_exempt``: task -> why) lists tasks whose random-trajectory tau is reported
    but not required, because a state potential barely reaches it (:mod:`research.tau_ceiling` measures what a
    regressor on the exact state reaches); the judgement is :func:`research.head_criteria.verdict`."""
    tau_exempt = tau_exempt or {}
    report = json.loads(report_path.read_text())
    by_task = {t["task"]: t for t in report["tasks"]}
    lines = ["| task | accuracy | best baseline | tau random | tau expert | meets criteria |",
             "|---|---|---|---|---|---|"]
    ok_all = True
    for task in tasks:
        t = by_task.get(task)
        if t is None:
            lines.append(f"| {task} | not evaluated | | | | no |")
            ok_all = False
            continue
        best = max(t["baselines"].values())
        tau_r, tau_e = t["tau_mean"]["random"], t["tau_mean"]["expert"]
        ok = all(verdict(t, True, tau_exempt))
        ok_all &= ok
        note = " (tau exempt: see the grid's tau_exempt)" if task in tau_exempt and ok else ""
        lines.append(f"| {task} | {t['accuracy']:.3f} | {best:.3f} | {tau_r:.3f} | {tau_e:.3f} | "
                     f"{'yes' if ok else 'no'}{note} |")
    return lines, ok_all


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grid", type=Path, default=GRID)
    p.add_argument("--modes", nargs="+", default=None, help="which of the grid's reward modes to run")
    p.add_argument("--seeds", nargs="+", type=int, default=None,
                   help="only these of the grid's seeds (default: all; two processes can split them)")
    p.add_argument("--tasks", nargs="+", default=None,
                   help="only these of the grid's tasks (default: all; two processes can split one seed's runs)")
    p.add_argument("--threads", type=int, default=0, help="torch threads per run (research.ppo --threads; 0: its "
                   "default). Two learned processes on 2 cores: 1 each")
    p.add_argument("--save-partial", nargs="+", default=None, metavar="RUN",
                   help="copy these runs' CSVs and last checkpoints from --out to the results (runs in flight)")
    p.add_argument("--relative-checkpoints", type=Path, default=None, metavar="FOLDER",
                   help="make the TensorBoard paths recorded in FOLDER's checkpoints relative (runs made with an "
                   "absolute --out by a checkout whose save_partial predates doing it itself)")
    p.add_argument("--restore-partial", nargs="+", default=None, metavar="RUN",
                   help="copy these committed partial runs into --out, for a checkout whose rl_grid.py predates "
                   "restoring them itself (the baselines' cdb78e6)")
    p.add_argument("--check-head", type=Path, default=None, help="a shipped head's name, a head directory or its "
                   "report.json: print its "
                   "table on the grid's tasks and whether it meets the criteria (accuracy above the best baseline, "
                   f"random tau >= {MIN_TAU_RANDOM} on each)")
    p.add_argument("--out", type=Path, default=Path("runs/rl-grid"), help="checkpoints, TensorBoard, live CSVs")
    p.add_argument("--results", type=Path, default=None, help="where finished runs are copied (default: the "
                   "grid file's folder)")
    a = p.parse_args()
    if a.check_head is not None:
        head = Path(head_path(str(a.check_head)))
        path = head / "report.json" if head.is_dir() else head
        grid = json.loads(a.grid.read_text())
        lines, ok = head_table(path, grid["tasks"], grid.get("tau_exempt"))
        print("\n".join(lines) + f"\n\n{path}: {'meets' if ok else 'does NOT meet'} the grid's criteria")
        sys.exit(0 if ok else 1)
    if a.relative_checkpoints:
        for z in sorted(a.relative_checkpoints.rglob("*.zip")):
            if relative_tensorboard_log(z):
                print(f"{z}: tensorboard_log made relative")
        return
    if a.save_partial:
        grid, results = json.loads(a.grid.read_text()), a.results or a.grid.parent
        for run in a.save_partial:
            print("\n".join(str(f) for f in save_partial(run, a.out, results)))
            settings = results / f"{run}.json"
            if settings.is_file():  # a run in flight names its head by this machine's path until it ends
                record_head(settings, grid["heads"].get(json.loads(settings.read_text())["mode"]))
        return
    if a.restore_partial:
        for run in a.restore_partial:
            restore_partial(run, a.results or a.grid.parent, a.out)
            there = (a.out / "checkpoints" / f"{run}.zip").is_file()
            print(f"{run}: {'a checkpoint in' if there else 'no checkpoint to restore into'} {a.out}")
        return
    if not a.modes:
        p.error("--modes is required (or --check-head, --save-partial, --restore-partial)")
    run_grid(a.grid, a.modes, a.out, a.results or a.grid.parent, a.seeds, a.threads, a.tasks)


if __name__ == "__main__":
    main()

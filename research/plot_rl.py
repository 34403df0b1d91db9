"""Fraction of runs solved vs training steps per reward mode, with 95% confidence intervals.

Reads the CSVs written by :mod:`research.ppo`. A run counts as solved from the first evaluation at which all its
rollouts succeeded (training stops there). Confidence intervals: Wilson score intervals of
the fraction of runs solved (:func:`ci95`).

  python -m research.plot_rl runs/rl --out rl.png [--diagnostics runs/rl/RUN_diagnostics.csv] [--per-task]
      [--compare OTHER_GRID_FOLDER ...] [--same-seeds] [--goal] [--learned-diagnostics diagnostics.png]
      [--markdown README.md]
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest


def load_runs(folder: Path) -> dict[str, list[list[dict]]]:
    runs: dict[str, list[list[dict]]] = defaultdict(list)
    for path in sorted(folder.glob("*.csv")):
        if path.stem.endswith("_diagnostics"):
            continue  # per-rollout shaping diagnostics, plotted by plot_diagnostics
        rows = read_rows(path)
        if rows:
            mode = rows[0]["mode"]
            if mode.startswith("shaped"):
                mode += f" x{float(rows[0]['scale']):g}" + encoder_note(path.with_suffix(".json"))
            runs[mode].append(rows)
    if not runs:
        raise ValueError(f"no research.ppo run CSVs in {folder}")
    return runs


def encoder_note(settings: Path) -> str:
    """", surrogate encoder" for a run whose head was trained on the seeded random-init surrogate, not DINOv3
    (read from the head's config.json through the run's settings), so no figure passes it off as DINOv3."""
    if not settings.is_file():
        return ""
    weights = json.loads(settings.read_text()).get("weights")
    if not weights:
        return ""
    from rewarding_dino_gym.hub.registry import shipped_or_path

    config = Path(shipped_or_path(weights)) / "config.json"
    if config.is_file() and json.loads(config.read_text()).get("surrogate"):
        return ", surrogate encoder"
    return ""


def first_solve(run: list[dict]) -> int | None:
    """The step of a run's first evaluation at which every rollout succeeded (None: never)."""
    return next((int(r["steps"]) for r in run if float(r["solved_fraction"]) >= 1.0), None)


def last_step(run: list[dict]) -> int:
    """The step of a run's last evaluation (the step cap, or less for a run still in progress)."""
    return max(int(r["steps"]) for r in run)


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def solved_curve(run: list[dict], grid: np.ndarray) -> np.ndarray:
    first = first_solve(run)
    last = last_step(run)
    curve = np.where(grid >= (first if first is not None else np.inf), 1.0, 0.0)
    return np.where(grid > last, np.nan if first is None else 1.0, curve)  # unknown past an unsolved run's end


def ci95(values: np.ndarray) -> tuple[float, float]:
    """95% Wilson score interval of the fraction of runs solved (``values``: 1 solved, 0 not; NaN: no run there).

    Wilson, not a bootstrap over runs: a bootstrap of 0 of 24 (or 3 of 3) solved is the single point 0 (or 1),
    which claims a certainty 24 runs cannot give; Wilson's 0 of 24 is [0, 0.14]."""
    values = values[np.isfinite(values)]
    if not len(values):
        return np.nan, np.nan
    if not np.isin(values, (0.0, 1.0)).all():
        raise ValueError(f"ci95 takes runs solved (0 or 1), got {sorted(set(values.tolist()) - {0.0, 1.0})[:3]}")
    ci = binomtest(int(values.sum()), len(values)).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def summary(runs: dict[str, list[list[dict]]]) -> list[str]:
    """Per reward mode: runs, solved, which (task, seed) solved and when, and where the others stopped (their last
    evaluation: the step cap, or less for a run still in progress)."""
    lines = ["| mode | runs | solved | solved runs: steps to first solve | not solved: last evaluation |",
             "|---|---|---|---|---|"]
    for mode, rs in sorted(runs.items()):
        solved: dict[str, list[str]] = defaultdict(list)
        stopped: Counter[int] = Counter()
        for run in sorted(rs, key=lambda r: (r[0]["task"], int(r[0]["seed"]))):
            first = first_solve(run)
            if first is None:
                stopped[last_step(run)] += 1
            else:
                solved[run[0]["task"]].append(f"s{run[0]['seed']} {first // 1000}k")
        which = "; ".join(f"{task} {', '.join(v)}" for task, v in solved.items()) or "-"
        rest = ", ".join(f"{n} at {steps // 1000}k" for steps, n in sorted(stopped.items(), reverse=True)) or "-"
        lines.append(f"| {mode} | {len(rs)} | {len(rs) - sum(stopped.values())}/{len(rs)} | {which} | {rest} |")
    return lines


def per_task_table(runs: dict[str, list[list[dict]]]) -> list[str]:
    """Steps to first solve per task x reward mode x seed ("-" where a run did not solve; its last step in
    brackets, so a run still in progress is told apart from one at the step cap)."""
    cell: dict[tuple[str, str], dict[int, str]] = defaultdict(dict)
    for mode, rs in runs.items():
        for run in rs:
            cell[(run[0]["task"], mode)][int(run[0]["seed"])] = run_cell(run, None)  # no cap: every run finished
    modes = sorted(runs)
    lines = ["| task | " + " | ".join(f"{m}: steps to solve per seed" for m in modes) + " |",
             "|---|" + "---|" * len(modes)]
    for task in sorted({t for t, _ in cell}):
        parts = []
        for m in modes:
            seeds = cell.get((task, m), {})
            parts.append(", ".join(f"s{s}: {seeds[s]}" for s in sorted(seeds)) or "not run")
        lines.append(f"| {task} | " + " | ".join(parts) + " |")
    return lines


def plot(runs: dict[str, list[list[dict]]], out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = sorted({int(r["steps"]) for rs in runs.values() for run in rs for r in run})
    grid = np.array(steps)
    fig, ax = plt.subplots(figsize=(7, 4))
    for mode, rs in sorted(runs.items()):
        curves = np.array([solved_curve(run, grid) for run in rs])
        seen = np.isfinite(curves).any(axis=0)  # steps no run has reached yet stay off the curve (NaN)
        mean = np.full(len(grid), np.nan)
        mean[seen] = np.nanmean(curves[:, seen], axis=0)
        lo, hi = zip(*(ci95(curves[:, k]) for k in range(len(grid))))
        ax.plot(grid, mean, "o-", label=f"{mode} ({len(rs)} runs)", alpha=0.8)
        ax.fill_between(grid, lo, hi, alpha=0.2)
    ax.set_xlabel("training steps")
    ax.set_ylabel("fraction of runs solved")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


@dataclass(frozen=True)
class Count:
    """Runs of one task x mode (or of one mode): ``finished`` ones solved, or stopped at the step cap; ``in_flight``
    ones neither yet (a run committed at a checkpoint, to be resumed), which count as neither solved nor failed."""

    solved: int = 0
    finished: int = 0
    in_flight: int = 0

    def cell(self) -> str:
        return f"{self.solved}/{self.finished}" + (f" + {self.in_flight} in flight" if self.in_flight else "")


def is_finished(run: list[dict], cap: int | None) -> bool:
    """Solved, or evaluated at the step cap ``cap`` (None: every run counts as finished); an empty CSV is not."""
    return bool(run) and (cap is None or first_solve(run) is not None or last_step(run) >= cap)


def count(rs: list[list[dict]], cap: int | None) -> Count:
    done = [run for run in rs if is_finished(run, cap)]
    return Count(sum(first_solve(run) is not None for run in done), len(done), len(rs) - len(done))


def grid_cap(folder: Path) -> int | None:
    """The step cap of the grid whose results are in ``folder`` (its ``grid.json``), or None where it has none."""
    spec = folder / "grid.json"
    return int(json.loads(spec.read_text())["ppo"]["steps"]) if spec.is_file() else None


def solved_by_task(runs: dict[str, list[list[dict]]], cap: int | None = None) -> dict[tuple[str, str], Count]:
    """``(task, mode) -> Count``; runs below the step cap ``cap`` and unsolved are in flight."""
    by: dict[tuple[str, str], list[list[dict]]] = defaultdict(list)
    for mode, rs in runs.items():
        for run in rs:
            by[run[0]["task"], mode].append(run)
    return {k: count(rs, cap) for k, rs in by.items()}


def comparison_table(grids: dict[str, dict[str, list[list[dict]]]],
                     caps: dict[str, int | None] | None = None) -> list[str]:
    """Two (or more) grids side by side: runs solved per task x mode in each, and overall with a 95% Wilson CI
    of the fraction solved (seeds, not single runs, are the unit: a single run does not repeat across CPUs).
    ``caps`` (grid -> step cap) tells runs in flight from finished ones; the CIs cover finished runs only."""
    caps = caps or {}
    names = list(grids)
    by = {g: solved_by_task(r, caps.get(g)) for g, r in grids.items()}
    modes = sorted({m for r in grids.values() for m in r})
    lines = ["| task | mode | " + " | ".join(f"{g}: solved" for g in names) + " |", "|---|---|" + "---|" * len(names)]
    for task in sorted({t for b in by.values() for t, _ in b}):
        for m in modes:
            cells = [by[g][task, m].cell() if (task, m) in by[g] else "not run" for g in names]
            lines.append(f"| {task} | {m} | " + " | ".join(cells) + " |")
    for m in modes:
        cells = [total_cell(count(grids[g].get(m, []), caps.get(g))) for g in names]
        lines.append(f"| **all** | {m} | " + " | ".join(cells) + " |")
    return lines


def run_cell(run: list[dict], cap: int | None) -> str:
    """A run's outcome: steps to first solve, "- (150k)" unsolved at its last evaluation, or in flight."""
    first = first_solve(run)
    if first is not None:
        return f"{first // 1000}k"
    return f"- ({last_step(run) // 1000}k)" + ("" if is_finished(run, cap) else " in flight")


def same_seed_table(grids: dict[str, dict[str, list[list[dict]]]],
                    caps: dict[str, int | None] | None = None) -> list[str]:
    """The first grid's runs beside the other grids' runs of the same (task, mode, seed): a paired comparison, so
    that two heads (or rewards) are told apart on the same seeds, not on seeds that may be easier. Only runs some
    other grid also ran are listed. Per mode, over the seeds finished in every grid shown: runs solved in each, and
    per other grid the discordant pairs (solved in one grid only) with the exact two-sided McNemar p (a binomial
    test of the discordant pairs), since the seeds, not the runs, are paired."""
    caps = caps or {}
    keyed = {g: {(r[0]["task"], m, int(r[0]["seed"])): r for m, rs in runs.items() for r in rs}
             for g, runs in grids.items()}
    first, *others = list(grids)
    shared = sorted(k for k in keyed[first] if any(k in keyed[g] for g in others))
    shown = [first, *(g for g in others if any(k in keyed[g] for k in shared))]
    lines = ["| task | mode | seed | " + " | ".join(f"{g}: steps to solve" for g in shown) + " |",
             "|---|---|---|" + "---|" * len(shown)]
    for task, mode, seed in shared:
        cells = [run_cell(keyed[g][task, mode, seed], caps.get(g)) if (task, mode, seed) in keyed[g] else "not run"
                 for g in shown]
        lines.append(f"| {task} | {mode} | s{seed} | " + " | ".join(cells) + " |")
    for mode in sorted({m for _, m, _ in shared}):
        done = [k for k in shared if k[1] == mode
                and all(k in keyed[g] and is_finished(keyed[g][k], caps.get(g)) for g in shown)]
        solved = {g: {k for k in done if first_solve(keyed[g][k]) is not None} for g in shown}
        cells = [f"**{len(solved[g])}/{len(done)}**" for g in shown]
        seeds = f"{len(done)} seed" + "s" * (len(done) != 1)
        lines.append(f"| **all, finished in every grid** | {mode} | {seeds} | " + " | ".join(cells) + " |")
        for g in shown[1:]:
            here, there = len(solved[first] - solved[g]), len(solved[g] - solved[first])
            p = binomtest(here, here + there).pvalue if here + there else 1.0
            lines.append(f"| discordant: {first} vs {g} | {mode} | {seeds} | solved only in {first}: "
                         f"{here}; only in {g}: {there}; exact McNemar p = {p:.2f} |" + " |" * (len(shown) - 1))
    return lines


def total_cell(c: Count) -> str:
    if not c.finished:
        return f"{c.in_flight} in flight" if c.in_flight else "not run"
    lo, hi = ci95(np.array([1.0] * c.solved + [0.0] * (c.finished - c.solved)))
    return f"**{c.solved}/{c.finished}** [{lo:.2f}, {hi:.2f}]" + (f" + {c.in_flight} in flight" if c.in_flight else "")


def goal_table(runs: dict[str, list[list[dict]]], grid: dict[str, Any]) -> list[str]:
    """Issue 35's goal for a grid (``grid``: its ``grid.json``), per task and overall, from its runs so far: learned
    >= dense in runs solved overall, and on every task that any reward solves at least once, learned solves more
    runs than sparse (or all of them, where sparse does). Each line is met, missed (no run still to come can change
    it) or open; runs in flight or not started are the ones to come."""
    cap, n, tasks = int(grid["ppo"]["steps"]), len(grid["seeds"]), list(grid["tasks"])
    learned = next((m for m in runs if m.startswith("shaped")), "shaped")
    by = solved_by_task(runs, cap)
    lines = ["| task | sparse | dense | learned | learned must solve | status |", "|---|---|---|---|---|---|"]
    statuses = []
    for task in tasks:
        c = {m: by.get((task, m), Count()) for m in ("sparse", "dense", learned)}
        sp, le = c["sparse"], c[learned]
        need = n if sp.solved == n else sp.solved + 1
        status = _status(le.solved, n - le.finished, need, n - sp.finished)
        if not any(x.solved for x in c.values()):
            status = "nothing: no reward solved it" + (" yet" if any(x.finished < n for x in c.values()) else "")
        else:
            statuses.append(status)
        cells = " | ".join(x.cell() for x in c.values())
        must = "-" if status.startswith("nothing") else f"{'all' if need == n else 'more than sparse'} ({need})"
        lines.append(f"| {task} | {cells} | {must} | {status} |")
    dense, le = count(runs.get("dense", []), cap), count(runs.get(learned, []), cap)
    total = n * len(tasks)
    overall = _status(le.solved, total - le.finished, dense.solved, total - dense.finished)
    lines.append(f"| **all** | {count(runs.get('sparse', []), cap).cell()} | {dense.cell()} | {le.cell()} | "
                 f"at least dense ({dense.solved}) | {overall} |")
    statuses.append(overall)
    verdict = "missed" if "missed" in statuses else "open" if any(s.startswith("open") for s in statuses) else "met"
    return [*lines, "", f"**goal: {verdict}**"]


def _status(solved: int, to_come: int, need: int, need_may_rise: int) -> str:
    """met / missed / open for ``solved`` runs (``to_come`` more to come) against ``need`` (which
    ``need_may_rise`` runs of the other arm still to come can raise)."""
    if solved >= need and not need_may_rise:
        return "met"
    if solved + to_come < need:
        return "missed"
    return f"open ({to_come} learned runs to come)"


def plot_diagnostics(path: Path, out: Path, title: str) -> Path:
    """The learned potential on the states PPO visits, per rollout: its level and spread, its Spearman correlation
    with the analytic reward, and the rollout's success rate (a ShapingDiagnostics CSV)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rewarding_dino_gym.shaping.diagnostics import read_diagnostics

    d = read_diagnostics(path)
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    axes[0].plot(d["steps"], d["phi_mean"], color="tab:orange", label="mean phi")
    axes[0].fill_between(d["steps"], d["phi_mean"] - d["phi_std"], d["phi_mean"] + d["phi_std"], color="tab:orange",
                         alpha=0.25, label="+- 1 std")
    axes[0].set_ylabel("learned potential")
    axes[1].plot(d["steps"], d["phi_spearman"], color="tab:blue")
    axes[1].axhline(0, color="grey", lw=0.8)
    axes[1].set_ylabel("Spearman(phi, analytic)")
    axes[1].set_ylim(-1.05, 1.05)
    axes[2].plot(d["steps"], d["success_rate"], color="tab:green")
    axes[2].set_ylabel("rollout success rate")
    axes[2].set_xlabel("training steps")
    axes[0].legend(fontsize=8)
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def learned_diagnostics(folder: Path) -> dict[str, dict[int, dict[str, Any]]]:
    """Task -> seed -> the run's diagnostics columns (ShapingDiagnostics CSV) and its first solve (None: not solved),
    for every learned run in ``folder`` that has both a run CSV and a diagnostics CSV."""
    from rewarding_dino_gym.shaping.diagnostics import read_diagnostics

    out: dict[str, dict[int, dict[str, Any]]] = defaultdict(dict)
    for path in sorted(folder.glob("*_diagnostics.csv")):
        run_csv = path.with_name(path.name[: -len("_diagnostics.csv")] + ".csv")
        rows = read_rows(run_csv) if run_csv.is_file() else []
        if not rows:
            continue
        first = first_solve(rows)
        out[rows[0]["task"]][int(rows[0]["seed"])] = {**read_diagnostics(path), "solved_at": first,
                                                      "best": max(float(r["solved_fraction"]) for r in rows)}
    if not out:
        raise ValueError(f"no learned runs with diagnostics (<run>_diagnostics.csv beside <run>.csv) in {folder}")
    return out


def _mean(x: np.ndarray) -> str:
    x = x[np.isfinite(x)]
    return f"{x.mean():.2f}" if len(x) else "-"


def diagnostics_table(diag: dict[str, dict[int, dict[str, Any]]], last: int = 5) -> list[str]:
    """Per learned run: the training-time agreement of phi with the analytic reward (per-episode Spearman, over all
    rollouts and the last ``last``), where phi sat at the end, and what the run reached."""
    lines = [f"| task | seed | rollouts | per-episode Spearman(phi, reward): all / last {last} | "
             f"mean phi, last {last} | env reward per step, last {last} | best evaluation | solved at |",
             "|---|---|---|---|---|---|---|---|"]
    for task in sorted(diag):
        for seed, d in sorted(diag[task].items()):
            rho = d["phi_spearman"]
            solved = f"{d['solved_at'] // 1000}k" if d["solved_at"] else "-"
            lines.append(f"| {task} | {seed} | {len(rho)} | {_mean(rho)} / {_mean(rho[-last:])} | "
                         f"{_mean(d['phi_mean'][-last:])} | {_mean(d['env_reward_mean'][-last:])} | "
                         f"{d['best']:.0%} | {solved} |")
    return lines


def plot_learned_diagnostics(diag: dict[str, dict[int, dict[str, Any]]], out: Path) -> Path:
    """One panel per task: per-episode Spearman(phi, reward) (solid) and mean phi (dotted) per rollout, per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    tasks = sorted(diag)
    cols = min(4, len(tasks))
    rows = -(-len(tasks) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), sharex=True, sharey=True, squeeze=False)
    for ax, task in zip(axes.flat, tasks):
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:.0f}k"))
        for seed, d in sorted(diag[task].items()):
            color = f"C{seed}"
            ok = np.isfinite(d["phi_spearman"])
            solved = f"solved {d['solved_at'] // 1000}k" if d["solved_at"] else f"best {d['best']:.0%}"
            ax.plot(d["steps"][ok], d["phi_spearman"][ok], color=color, lw=1.2, label=f"s{seed} ({solved})")
            ax.plot(d["steps"], d["phi_mean"], color=color, lw=1, ls=":")
        ax.axhline(0, color="grey", lw=0.6)
        ax.set_title(task, fontsize=9)
        ax.set_ylim(-1.05, 1.05)
        ax.legend(fontsize=7, loc="lower left")
    for ax in axes.flat[len(tasks):]:
        ax.axis("off")
    fig.supxlabel("training steps")
    fig.supylabel("solid: per-episode Spearman(phi, reward); dotted: mean phi")
    fig.suptitle("The learned potential on PPO's own training episodes, per rollout", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


BEGIN, END = "<!-- research.plot_rl tables: begin -->", "<!-- research.plot_rl tables: end -->"


def write_block(page: Path, text: str, markers: tuple[str, str] = (BEGIN, END)) -> Path:
    """Put ``text`` between the page's begin and end ``markers`` (what was there goes), so that a results page is
    regenerated by the command that prints its tables, not pasted by hand."""
    begin, end = markers
    old = page.read_text()
    if old.count(begin) != 1 or old.count(end) != 1 or old.index(begin) > old.index(end):
        raise ValueError(f"{page} needs one {begin} line and, after it, one {end} line around its tables")
    head, rest = old.split(begin)
    page.write_text(f"{head}{begin}\n{text}\n{end}{rest.split(end)[1]}")
    return page


def finished_runs(runs: dict[str, list[list[dict]]], cap: int | None) -> dict[str, list[list[dict]]]:
    """``runs`` without the runs still to be resumed (below the step cap ``cap`` and unsolved)."""
    return {m: kept for m, rs in runs.items() if (kept := [r for r in rs if is_finished(r, cap)])}


def tables(folder: Path, per_task: bool = False, compare: list[Path] | None = None, goal: bool = False,
           diagnostics: bool = False, runs: dict[str, list[list[dict]]] | None = None,
           diag: dict[str, dict[int, dict[str, Any]]] | None = None, same_seeds: bool = False,
           finished_only: bool = False) -> str:
    """The markdown tables of the grid in ``folder`` that the command line asks for, in order, as one text.
    ``runs`` and ``diag`` are ``folder``'s :func:`load_runs` and :func:`learned_diagnostics`, when the caller has
    them already (they are read here otherwise). ``finished_only``: every grid's runs still to be resumed are left
    out (a page for readers shows results, not run states; a grid's own README shows both)."""
    runs = load_runs(folder) if runs is None else runs
    load = (lambda f: finished_runs(load_runs(f), grid_cap(f))) if finished_only else load_runs
    runs = finished_runs(runs, grid_cap(folder)) if finished_only else runs
    blocks = [summary(runs)]
    if per_task:
        blocks.append(per_task_table(runs))
    if compare:
        grids = {folder.name: runs, **{f.name: load(f) for f in compare}}
        caps = {f.name: grid_cap(f) for f in [folder, *compare]}
        blocks.append(comparison_table(grids, caps))
        if same_seeds:
            blocks.append(same_seed_table(grids, caps))
    if goal:
        blocks.append(goal_table(runs, json.loads((folder / "grid.json").read_text())))
    if diagnostics:
        blocks.append(diagnostics_table(learned_diagnostics(folder) if diag is None else diag))
    return "\n\n".join("\n".join(b) for b in blocks)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path)
    ap.add_argument("--out", type=Path, default=Path("rl.png"))
    ap.add_argument("--title", default="PPO (SB3 defaults): fraction of runs solved (95% Wilson CI)")
    ap.add_argument("--diagnostics", type=Path, default=None, help="also plot this ShapingDiagnostics CSV")
    ap.add_argument("--diagnostics-out", type=Path, default=Path("diagnostics.png"))
    ap.add_argument("--per-task", action="store_true", help="also print steps to solve per task x mode x seed")
    ap.add_argument("--compare", type=Path, nargs="+", default=None, metavar="FOLDER",
                    help="other grids' result folders: print runs solved per task x mode beside this folder's")
    ap.add_argument("--same-seeds", action="store_true",
                    help="also print this folder's runs beside the --compare folders' runs of the same task, mode "
                         "and seed (a paired comparison)")
    ap.add_argument("--goal", action="store_true",
                    help="also check the grid's goal (issue 35) from FOLDER/grid.json: met, missed or open per task")
    ap.add_argument("--learned-diagnostics", type=Path, default=None, metavar="PNG",
                    help="also print a table of every learned run's diagnostics CSV in FOLDER and plot them there")
    ap.add_argument("--markdown", type=Path, nargs="+", default=None, metavar="PAGE",
                    help=f"also write the tables into these pages, between their {BEGIN} and {END} lines")
    ap.add_argument("--finished-only", action="store_true",
                    help="leave out every grid's runs still to be resumed (pages for readers: results, no run states)")
    args = ap.parse_args()
    if args.same_seeds and not args.compare:
        ap.error("--same-seeds pairs this folder's runs with other grids' runs: name those with --compare FOLDER")
    if args.diagnostics:
        print(f"wrote {plot_diagnostics(args.diagnostics, args.diagnostics_out, args.diagnostics.stem)}")
    runs = load_runs(args.folder)  # read once: the tables and the figure show the same files
    diag = learned_diagnostics(args.folder) if args.learned_diagnostics else None
    text = tables(args.folder, args.per_task, args.compare, args.goal, diag is not None, runs, diag,
                  args.same_seeds, args.finished_only)
    print(text)
    for page in args.markdown or []:
        print(f"wrote the tables into {write_block(page, text)}")
    if args.learned_diagnostics:
        print(f"wrote {plot_learned_diagnostics(diag, args.learned_diagnostics)}")
    print(f"wrote {plot(runs, args.out, args.title)}")


if __name__ == "__main__":
    main()

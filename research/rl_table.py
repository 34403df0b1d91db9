"""One table of the RL results a reader can trust: every grid pooled, per task and overall.

The arms (sparse, dense, the oracle potential, each learned head that ran) and the grid folders each arm's runs come
from are fixed in a table file (``research/results/rl-table.json``), so that no reader meets one selected grid: an
arm is every finished run of its reward over every seed any grid ran it on. Per task and arm: runs solved of runs
finished, with a 95% Wilson interval of the fraction solved (seeds, not single runs, are the unit: PPO's float sums
differ across CPU kinds), and the median steps to the first 10/10 evaluation over all finished runs (unsolved runs
count as never solving, so the median is ``>cap`` once half of them did not solve).

A learned arm (or a ``variant``: the oracle at another shaping setting, in the sweep's table) is judged by its
**share of the oracle's gain**: ``(L - S) / (O - S)`` of the fractions solved, over
the (task, seed) runs all three arms finished, where the oracle beats sparse (overall: every such task's runs
pooled). Its 95% interval is a bootstrap over those runs, resampled within each task and paired across the arms (a
resample draws a task's (seed) runs and takes each arm's outcome on them), 10,000 resamples, seed 0.

  python -m research.rl_table research/results/rl-table.json --markdown README.md docs/results/rl-grid.md \
      --figure research/results/rl-table.png

A source may name the ``seeds`` it contributes (default: all it ran), so that two folders' arms compare on the same
seeds.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from research.plot_rl import ci95, first_solve, grid_cap, is_finished, load_runs, write_block

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- research.rl_table: begin -->", "<!-- research.rl_table: end -->"
RESAMPLES = 10_000


@dataclass(frozen=True)
class Arm:
    """One row group of the table: a label, its role (sparse, dense, oracle, learned, variant) and its runs'
    sources, each a results folder (relative to the repository), the run mode label there
    (``research.plot_rl.load_runs``) and the seeds it contributes (empty: all)."""

    label: str
    role: str
    sources: tuple[tuple[str, str], ...]
    seeds: tuple[tuple[int, ...], ...] = ()


@dataclass(frozen=True)
class Outcome:
    """A finished run: first solved at ``steps`` (None: not within ``cap``), from the results ``folder``."""

    steps: int | None
    cap: int
    folder: str = ""


def read_table_file(path: Path) -> tuple[list[Arm], list[str], str]:
    """The arms, the tasks (in the table's order) and the note of a table file."""
    spec = json.loads(path.read_text())
    arms = [Arm(a["label"], a["role"], tuple((s["folder"], s["mode"]) for s in a["sources"]),
                tuple(tuple(s.get("seeds", ())) for s in a["sources"])) for a in spec["arms"]]
    roles = [a.role for a in arms]
    for needed in ("sparse", "oracle"):
        if roles.count(needed) != 1:
            raise ValueError(f"{path}: the table needs exactly one arm of role {needed!r}, got roles {roles}")
    return arms, list(spec["tasks"]), spec.get("note", "")


def outcomes(arm: Arm, root: Path = ROOT) -> dict[tuple[str, int], Outcome]:
    """``(task, seed) -> Outcome`` of the arm's finished runs (runs in flight are left out); a (task, seed) found in
    two sources is an error, since pooling must not count a seed twice."""
    out: dict[tuple[str, int], Outcome] = {}
    for i, (folder, mode) in enumerate(arm.sources):
        keep = arm.seeds[i] if i < len(arm.seeds) else ()
        runs = load_runs(root / folder)
        if mode not in runs:
            raise ValueError(f"arm {arm.label!r}: {folder} has no runs of mode {mode!r} (it has {sorted(runs)})")
        cap = grid_cap(root / folder)
        for run in runs[mode]:
            if not is_finished(run, cap):
                continue
            key = (run[0]["task"], int(run[0]["seed"]))
            if keep and key[1] not in keep:
                continue
            if key in out:
                raise ValueError(f"arm {arm.label!r}: {key} is in two of its sources")
            out[key] = Outcome(first_solve(run), cap or max(int(r["steps"]) for r in run), folder)
    return out


def median_steps(runs: list[Outcome]) -> str:
    """The median steps to solve over all runs, unsolved ones as never: ``125k``, or ``>150k`` when censored."""
    if not runs:
        return "-"
    ordered = sorted(np.inf if r.steps is None else r.steps for r in runs)
    mid = ordered[(len(ordered) - 1) // 2] if len(ordered) % 2 else (ordered[len(ordered) // 2 - 1]
                                                                    + ordered[len(ordered) // 2]) / 2
    return f">{max(r.cap for r in runs) // 1000}k" if not np.isfinite(mid) else f"{mid / 1000:g}k"


def cell(runs: list[Outcome]) -> str:
    if not runs:
        return "not run"
    solved = sum(r.steps is not None for r in runs)
    lo, hi = ci95(np.array([float(r.steps is not None) for r in runs]))
    return f"{solved}/{len(runs)} [{lo:.2f}, {hi:.2f}]; {median_steps(runs)}"


def share(learned: np.ndarray, sparse: np.ndarray, oracle: np.ndarray) -> float:
    """(L - S) / (O - S) of the fractions solved (NaN where the oracle does not beat sparse)."""
    gain = oracle.mean() - sparse.mean()
    return float((learned.mean() - sparse.mean()) / gain) if gain > 0 else float("nan")


def share_with_ci(by_task: dict[str, np.ndarray], rng: np.random.Generator) -> tuple[float, float, float]:
    """The pooled share and its 95% bootstrap interval; ``by_task[task]``: (runs, 3) of 0/1 for learned, sparse,
    oracle on the runs all three finished, resampled within each task."""
    pooled = np.concatenate(list(by_task.values()))
    point = share(pooled[:, 0], pooled[:, 1], pooled[:, 2])
    draws = []
    for _ in range(RESAMPLES):
        sample = np.concatenate([m[rng.integers(0, len(m), len(m))] for m in by_task.values()])
        draws.append(share(sample[:, 0], sample[:, 1], sample[:, 2]))
    draws = np.asarray(draws)
    draws = draws[np.isfinite(draws)]  # resamples in which the oracle happens not to beat sparse have no share
    lo, hi = np.percentile(draws, [2.5, 97.5]) if len(draws) else (np.nan, np.nan)
    return point, float(lo), float(hi)


def shares(arms: list[Arm], got: dict[str, dict[tuple[str, int], Outcome]], tasks: list[str]) -> list[str]:
    """Per learned arm: its share of the oracle's gain overall and per task where the oracle beats sparse."""
    sparse = next(a.label for a in arms if a.role == "sparse")
    oracle = next(a.label for a in arms if a.role == "oracle")
    lines = ["| arm | runs compared | share of the oracle's gain, overall [95% CI] | per task (where the "
             "oracle beats sparse) |", "|---|---|---|---|"]
    rng = np.random.default_rng(0)
    for arm in (a for a in arms if a.role in ("learned", "variant")):
        by_task: dict[str, np.ndarray] = {}
        for task in tasks:
            keys = sorted(k for k in got[arm.label] if k[0] == task and k in got[sparse] and k in got[oracle])
            m = np.array([[got[x][k].steps is not None for x in (arm.label, sparse, oracle)] for k in keys], float)
            if len(keys) and m[:, 2].mean() > m[:, 1].mean():
                by_task[task] = m
        if not by_task:
            lines.append(f"| {arm.label} | 0 | - (the oracle beats sparse on no task these runs share) | - |")
            continue
        point, lo, hi = share_with_ci(by_task, rng)
        per_task = "; ".join(f"{t}: {share(m[:, 0], m[:, 1], m[:, 2]):+.2f} (n={len(m)})" for t, m in by_task.items())
        n = sum(len(m) for m in by_task.values())
        lines.append(f"| {arm.label} | {n} | **{point:+.2f}** [{lo:+.2f}, {hi:+.2f}] | {per_task} |")
    return lines


def headline(arms: list[Arm], got: dict[str, dict[tuple[str, int], Outcome]], tasks: list[str]) -> str:
    """One sentence a reader takes away: every arm's pooled runs solved, and on how many tasks the oracle beats
    sparse (the only tasks on which a learned head's share of the oracle's gain is defined)."""
    solved = {a.label: (sum(o.steps is not None for o in got[a.label].values()), len(got[a.label])) for a in arms}
    sparse = next(a.label for a in arms if a.role == "sparse")
    oracle = next(a.label for a in arms if a.role == "oracle")

    def rate(label: str, task: str) -> float:
        runs = [o.steps is not None for (t, _), o in got[label].items() if t == task]
        return float(np.mean(runs)) if runs else float("nan")

    beats = [t for t in tasks if rate(oracle, t) > rate(sparse, t)]
    pooled = ", ".join(f"{a.label} {solved[a.label][0]}/{solved[a.label][1]}" for a in arms)
    folders: dict[str, list[str]] = defaultdict(list)
    for a in arms:
        for folder in sorted({o.folder for o in got[a.label].values()}):
            runs = [o for o in got[a.label].values() if o.folder == folder]
            folders[folder].append(f"{a.label} {sum(o.steps is not None for o in runs)}/{len(runs)}")
    per_grid = "; ".join(f"`{Path(f).name}`: {', '.join(v)}" for f, v in folders.items())
    what = " (learned heads on the surrogate encoder, not DINOv3)" if any(a.role == "learned" for a in arms) else ""
    return (f"**Headline{what}:** runs solved, every grid pooled: "
            f"{pooled}. Per results folder: {per_grid}. The oracle beats sparse on {len(beats)} of the "
            f"{len(tasks)} tasks ({', '.join(beats) or 'none'}): only there does an arm's share of the "
            "oracle's gain exist.")


def table(arms: list[Arm], tasks: list[str], root: Path = ROOT,
          got: dict[str, dict[tuple[str, int], Outcome]] | None = None) -> str:
    """The per-task table and the shares, as Markdown (``got``: the arms' outcomes when already read)."""
    got = got or {a.label: outcomes(a, root) for a in arms}
    by: dict[str, dict[str, list[Outcome]]] = {a.label: defaultdict(list) for a in arms}
    for label, runs in got.items():
        for (task, _), o in runs.items():
            by[label][task].append(o)
    head = "| task | " + " | ".join(a.label for a in arms) + " |"
    lines = [head, "|---|" + "---|" * len(arms)]
    for task in tasks:
        lines.append(f"| {task} | " + " | ".join(cell(by[a.label].get(task, [])) for a in arms) + " |")
    lines.append("| **all** | " + " | ".join(f"**{cell(list(got[a.label].values()))}**" for a in arms) + " |")
    seeds = {a.label: sorted({s for _, s in got[a.label]}) for a in arms}
    note = "; ".join(f"{a.label}: seeds {', '.join(map(str, seeds[a.label]))}" for a in arms)
    legend = ("Cells: runs solved (10/10 deterministic evaluation rollouts) of runs finished [95% Wilson interval]; "
              f"median steps to solve over all finished runs (`>cap`: half or more did not solve). Seeds per arm: "
              f"{note}.")
    return "\n".join([headline(arms, got, tasks), "", *lines, "", legend, "", *shares(arms, got, tasks)])


def figure(arms: list[Arm], tasks: list[str], out: Path, root: Path = ROOT,
           got: dict[str, dict[tuple[str, int], Outcome]] | None = None) -> Path:
    """Fraction of runs solved per task and arm, every grid pooled, with 95% Wilson intervals (the table as a
    picture: tasks no arm solves are drawn too, so a reader sees how few decide); ``got``: the arms' outcomes when
    already read (:func:`outcomes`), so the CSVs are read once."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    got = got or {a.label: outcomes(a, root) for a in arms}
    fig, ax = plt.subplots(figsize=(max(7.0, 1.1 * (len(tasks) + 1)), 4.2))
    width = 0.8 / len(arms)
    for i, arm in enumerate(arms):
        for j, task in enumerate([*tasks, "all"]):
            runs = [o for (t, _), o in got[arm.label].items() if task in ("all", t)]
            if not runs:
                continue
            solved = np.array([float(o.steps is not None) for o in runs])
            lo, hi = ci95(solved)
            x = j + (i - (len(arms) - 1) / 2) * width
            ax.bar(x, solved.mean(), width, color=f"C{i}", label=arm.label if j == 0 else None)
            ax.errorbar(x, solved.mean(), yerr=[[solved.mean() - lo], [hi - solved.mean()]], color="k", lw=0.8,
                        capsize=2)
    ax.set_xticks(range(len(tasks) + 1), [t.removesuffix("-v3") for t in tasks] + ["all"], rotation=30, ha="right")
    ax.set_ylabel("runs solved (10/10), 95% Wilson CI")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    ax.set_title("PPO at 150k steps, every grid pooled", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("table", type=Path, help="the table file: arms, their sources, the tasks")
    ap.add_argument("--markdown", type=Path, nargs="+", default=None, metavar="PAGE",
                    help=f"also write the table into these pages, between their {BEGIN} and {END} lines")
    ap.add_argument("--figure", type=Path, default=None, help="also draw the fractions solved into this PNG")
    a = ap.parse_args(argv)
    arms, tasks, _ = read_table_file(a.table)
    got = {arm.label: outcomes(arm) for arm in arms}
    text = table(arms, tasks, got=got)
    print(text)
    for page in a.markdown or []:
        print(f"wrote the table into {write_block(page, text, (BEGIN, END))}")
    if a.figure is not None:
        print(f"wrote {figure(arms, tasks, a.figure, got=got)}")


if __name__ == "__main__":
    main()

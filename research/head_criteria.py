"""Does a head candidate meet a grid file's ``heads_note``? The whole check, from committed reports.

Issue 35's criteria for the learned runs' head (``research/results/rl-grid-s345/grid.json``, fixed before any
learned run), each read from ``rdino evaluate`` reports:

1. on the evaluation set (seed-1 layouts, every training task): accuracy above the best trivial baseline on each
   task the head trained on, less the grid file's ``baseline_exempt`` tasks (reported, marked exempt);
2. on the same set: random-trajectory Kendall tau >= :data:`MIN_TAU_RANDOM` on each grid task, less the grid
   file's ``tau_exempt`` tasks;
3. on the held-out seed-2 PPO states (``rl-grid/policy-states-s2/steps150`` and ``steps500``): accuracy among
   them higher, and overrating lower, than the reference head's reports on the same datasets.

It also prints criterion 3 per task, for the record (:func:`policy_task_rows`), and names the tasks where the
candidate is worse than the reference there: a gain over all tasks can hide a loss on one.

Usage (exit status 0 when every criterion is met)::

  python -m research.head_criteria --grid research/results/rl-grid-s345/grid.json \\
      --report HEAD/report/report.json --policy HEAD/report-policy-s2-150/report.json \\
      HEAD/report-policy-s2-500/report.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: A learned runs' head must beat its best trivial baseline on each grid task and rank random trajectories with
#: a mean Kendall tau of at least this on each (PPO explores with near-random trajectories first). Both grid files'
#: checks (``rl_grid --check-head`` and this module) judge a task with :func:`verdict`.
MIN_TAU_RANDOM = 0.3

RESULTS = Path(__file__).resolve().parent / "results"
#: The grid head's reports on the held-out PPO states (the reference of criterion 3), per episode length.
REFERENCE = tuple(RESULTS / "rl-grid" / "policy-states-s2" / f"steps{n}" / "report.json" for n in (150, 500))


def _load(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def verdict(t: dict, grid_task: bool, tau_exempt: dict[str, str] | None = None,
            baseline_exempt: dict[str, str] | None = None) -> tuple[bool, bool]:
    """One task's row of an evaluation report (``report["tasks"][i]``) judged: (accuracy above its best trivial
    baseline or the task ``baseline_exempt``, random tau >= :data:`MIN_TAU_RANDOM` or not required). Tau is
    required of grid tasks only, less ``tau_exempt`` (task -> why: a state potential barely reaches it, which
    :mod:`research.tau_ceiling` measures)."""
    task, tau = t["task"], t["tau_mean"]["random"]
    beats = t["accuracy"] > max(t["baselines"].values()) or task in (baseline_exempt or {})
    tau_ok = not grid_task or task in (tau_exempt or {}) or (tau is not None and tau >= MIN_TAU_RANDOM)
    return beats, tau_ok


def task_rows(report: dict, grid_tasks: list[str], tau_exempt: dict[str, str],
              baseline_exempt: dict[str, str] | None = None) -> tuple[list[str], bool]:
    """Criteria 1 and 2: one markdown row per trained task, and whether all of them pass. A task in
    ``baseline_exempt`` (task -> why) that loses to its baseline is shown as such, marked exempt, and passes."""
    baseline_exempt = baseline_exempt or {}
    lines = [f"| task | accuracy | best baseline | beats it | tau random | tau >= {MIN_TAU_RANDOM:.1f} |",
             "|---|---|---|---|---|---|"]
    ok_all = True
    for t in report["tasks"]:
        if t["task"] not in report["trained_tasks"]:
            continue  # a held-out task (drawer-close) is reported by rdino evaluate, not judged here
        beats, tau_ok = verdict(t, t["task"] in grid_tasks, tau_exempt, baseline_exempt)
        best = max(t["baselines"].values())
        beat_cell = "yes" if t["accuracy"] > best else (
            "no (exempt)" if beats else "**no**")
        tau_cell = ("(not a grid task)" if t["task"] not in grid_tasks else "exempt" if t["task"] in tau_exempt
                    else "yes" if tau_ok else "**no**")
        ok_all &= beats and tau_ok
        lines.append(f"| {t['task']} | {t['accuracy']:.3f} | {best:.3f} | {beat_cell} | "
                     f"{t['tau_mean']['random']:.3f} | {tau_cell} |")
    return lines, ok_all


def policy_rows(policy: list[Path], reference: tuple[Path, ...] = REFERENCE) -> tuple[list[str], bool]:
    """Criterion 3: accuracy among the held-out PPO states (higher) and their overrating (lower), per length."""
    lines = ["| held-out PPO states | accuracy among them (reference) | overrating (reference) | tau per rollout "
             "(reference) | met |", "|---|---|---|---|---|"]
    ok_all = True
    for mine_path, ref_path in zip(policy, reference, strict=True):
        mine, ref = (_load(p)["overall"]["policy_states"] for p in (mine_path, ref_path))
        ok = mine["accuracy"] > ref["accuracy"] and mine["overrating"] < ref["overrating"]
        ok_all &= ok
        lines.append(f"| {ref_path.parent.name} | {mine['accuracy']:.3f} ({ref['accuracy']:.3f}) | "
                     f"{mine['overrating']:+.3f} ({ref['overrating']:+.3f}) | {mine['tau_mean']:.3f} "
                     f"({ref['tau_mean']:.3f}) | {'yes' if ok else '**no**'} |")
    return lines, ok_all


def policy_task_rows(policy: list[Path], reference: tuple[Path, ...] = REFERENCE) -> tuple[list[str], list[str]]:
    """Criterion 3 per task, for the record (the grid file judges it over all tasks at once): accuracy among the
    held-out PPO states and overrating per task and episode length, the reference's beside. Returns the rows and
    the tasks where the candidate is worse than the reference on either, at any length (bold in the rows).

    Why: head v4 beat the reference overall (0.720 vs 0.707 at 500 steps) while ranking window-open's states at
    0.603 against 0.859, and its window-open s3 run then stalled at φ's top short of the handle
    (``rl-grid-s345/README.md``)."""
    lines = ["| task | length | accuracy among them (reference) | overrating (reference) |", "|---|---|---|---|"]
    worse: list[str] = []
    for mine_path, ref_path in zip(policy, reference, strict=True):
        ref_tasks = {t["task"]: t["policy_states"] for t in _load(ref_path)["tasks"] if t.get("policy_states")}
        for t in _load(mine_path)["tasks"]:
            mine, ref = t.get("policy_states"), ref_tasks.get(t["task"])
            if not mine or not ref:
                continue  # a task without policy states in either report has nothing to compare
            acc_worse, over_worse = mine["accuracy"] < ref["accuracy"], mine["overrating"] > ref["overrating"]
            if (acc_worse or over_worse) and t["task"] not in worse:
                worse.append(t["task"])
            acc = f"{mine['accuracy']:.3f} ({ref['accuracy']:.3f})"
            over = f"{mine['overrating']:+.3f} ({ref['overrating']:+.3f})"
            lines.append(f"| {t['task']} | {ref_path.parent.name} | {f'**{acc}**' if acc_worse else acc} | "
                         f"{f'**{over}**' if over_worse else over} |")
    return lines, worse


def compare_rows(reports: dict[str, Path]) -> list[str]:
    """Several heads' reports on one evaluation set, per task: accuracy (the best trivial baseline's) and random
    tau, heads in the order given."""
    loaded = {name: {t["task"]: t for t in _load(path)["tasks"]} for name, path in reports.items()}
    first = next(iter(loaded.values()))
    lines = ["| task | best baseline | " + " | ".join(f"{n}: accuracy / tau random" for n in loaded) + " |",
             "|---|---|" + "---|" * len(loaded)]
    for task, t in first.items():
        best = max(t["baselines"].values())
        cells = []
        for by_task in loaded.values():
            row = by_task.get(task)
            cells.append("-" if row is None else (f"{'**' if row['accuracy'] <= best else ''}{row['accuracy']:.3f}"
                                                  f"{'**' if row['accuracy'] <= best else ''} / "
                                                  f"{row['tau_mean']['random']:.3f}"))
        lines.append(f"| {task} | {best:.3f} | " + " | ".join(cells) + " |")
    return lines + ["", "Bold: at or below the best trivial baseline."]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--grid", type=Path, required=True, help="the grid file whose heads_note is checked")
    p.add_argument("--report", type=Path, required=True, help="the head's report.json on the evaluation set")
    p.add_argument("--policy", type=Path, nargs=2, required=True, metavar=("STEPS150", "STEPS500"),
                   help="the head's report.json on policy-eval-s2-150 and policy-eval-s2-500")
    p.add_argument("--compare", nargs="+", default=[], metavar="NAME=REPORT",
                   help="also print these heads' reports on the same evaluation set beside this one, per task")
    a = p.parse_args()
    if a.compare:
        pairs = dict(c.split("=", 1) for c in a.compare)
        print("\n".join(compare_rows({"this head": a.report, **{k: Path(v) for k, v in pairs.items()}})) + "\n")
    grid = _load(a.grid)
    tasks, ok_tasks = task_rows(_load(a.report), grid["tasks"], grid.get("tau_exempt") or {},
                               grid.get("baseline_exempt"))
    pol, ok_pol = policy_rows(a.policy)
    per_task, worse = policy_task_rows(a.policy)
    ok = ok_tasks and ok_pol
    print("\n".join(tasks + [""] + pol + ["", "Per task (for the record, not a criterion; bold: worse than the "
                                           "reference):"] + per_task))
    if worse:
        print(f"\nworse than the reference on the held-out PPO states of: {', '.join(worse)}")
    print(f"\n{'meets' if ok else 'does NOT meet'} {a.grid}'s heads_note")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()

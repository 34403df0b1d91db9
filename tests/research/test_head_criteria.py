"""research.head_criteria: the committed candidate v3 fails heads_note exactly where its README says, and a
report that clears every bar passes."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

from research.head_criteria import MIN_TAU_RANDOM, REFERENCE, policy_rows, policy_task_rows, task_rows, verdict

ROOT = Path(__file__).resolve().parents[2]
GRID = ROOT / "research" / "results" / "rl-grid-s345" / "grid.json"
V3 = GRID.parent / "head-candidate-v3"


def _grid() -> dict:
    return json.loads(GRID.read_text())


def test_candidate_v3_fails_on_assembly_door_lock_and_the_policy_states():
    grid = _grid()
    lines, ok = task_rows(json.loads((V3 / "report" / "report.json").read_text()), grid["tasks"],
                          grid["tau_exempt"])
    failing = [row.split(" | ")[0].strip("| ") for row in lines[2:] if "**no**" in row]
    assert not ok and failing == ["assembly-v3", "door-lock-v3"]
    assert any(row.startswith("| door-open-v3 ") and "exempt" in row for row in lines)
    assert not any("drawer-close" in row for row in lines)  # held out of training: not judged
    rows, ok = policy_rows([V3 / f"report-policy-s2-{n}" / "report.json" for n in (150, 500)])
    assert not ok and sum("**no**" in r for r in rows) == 2
    assert "0.683 (0.697)" in rows[2] and "+0.019 (+0.036)" in rows[2]


def test_the_reference_does_not_beat_itself():
    assert not policy_rows(list(REFERENCE))[1]  # strictly higher accuracy and lower overrating are required


def test_a_report_clearing_every_bar_passes(tmp_path):
    report = json.loads((V3 / "report" / "report.json").read_text())
    for t in report["tasks"]:
        t["accuracy"] = max(t["baselines"].values()) + 0.01
        t["tau_mean"]["random"] = max(t["tau_mean"]["random"], 0.31)
    (tmp_path / "report.json").write_text(json.dumps(report))
    policy = []
    for ref in REFERENCE:
        r = copy.deepcopy(json.loads(ref.read_text()))
        r["overall"]["policy_states"]["accuracy"] += 0.001
        r["overall"]["policy_states"]["overrating"] -= 0.001
        policy.append(tmp_path / f"{ref.parent.name}.json")
        policy[-1].write_text(json.dumps(r))
    cmd = [sys.executable, "-m", "research.head_criteria", "--grid", str(GRID), "--report",
           str(tmp_path / "report.json"), "--policy", *map(str, policy)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "meets" in done.stdout and "**no**" not in done.stdout
    policy[0].write_text(json.dumps(json.loads(REFERENCE[0].read_text())))  # back to the reference: not better
    assert subprocess.run(cmd, cwd=ROOT, capture_output=True).returncode == 1


def test_compare_rows_put_heads_side_by_side_and_mark_losses():
    from research.head_criteria import compare_rows

    grid_head = ROOT / "weights" / "rdino-surrogate-v2-s16d4-64m02-24task" / "report.json"
    lines = compare_rows({"v3": V3 / "report" / "report.json", "grid head": grid_head})
    row = next(r for r in lines if r.startswith("| door-lock-v3 "))
    assert row == "| door-lock-v3 | 0.774 | **0.667** / 0.133 | **0.723** / 0.391 |"  # both lose there
    row = next(r for r in lines if r.startswith("| handle-press-side-v3 "))
    # v3 fixed it, the grid head lost
    assert row.rstrip(" |").split(" | ")[2:4] == ["0.951 / 0.701", "**0.843** / 0.739"]


def test_a_baseline_exemption_passes_its_task_only_and_shows_the_loss():
    grid = _grid()
    v4 = json.loads((GRID.parent / "head-candidate-v4" / "uniform" / "report" / "report.json").read_text())
    assert not task_rows(v4, grid["tasks"], grid["tau_exempt"])[1]  # without it, door-lock fails v4
    lines, ok = task_rows(v4, grid["tasks"], grid["tau_exempt"], grid["baseline_exempt"])
    assert ok and "| door-lock-v3 | 0.628 | 0.774 | no (exempt) |" in "\n".join(lines)
    assert set(grid["baseline_exempt"]).isdisjoint(grid["tasks"])  # no grid task is exempt from it
    worse = copy.deepcopy(v4)
    row = next(t for t in worse["tasks"] if t["task"] == "door-unlock-v3")
    row["accuracy"] = max(row["baselines"].values())  # a tie is a loss, and door-unlock has no exemption
    lines, ok = task_rows(worse, grid["tasks"], grid["tau_exempt"], grid["baseline_exempt"])
    assert not ok and [r.split(" | ")[0].strip("| ") for r in lines[2:] if "**no**" in r] == ["door-unlock-v3"]


def test_verdict_judges_baseline_and_tau_as_each_grid_file_says():
    row = {"task": "door-lock-v3", "accuracy": 0.70, "baselines": {"reward_of_first": 0.77, "random": 0.5},
           "tau_mean": {"random": MIN_TAU_RANDOM - 0.01, "expert": 0.9}}
    assert verdict(row, True) == (False, False)  # below the best baseline, tau just short of the bar
    assert verdict(row, True, {"door-lock-v3": "why"}, {"door-lock-v3": "why"}) == (True, True)  # both exempt
    assert verdict(row, False) == (False, True)  # tau is asked of grid tasks only
    at_bar = {**row, "accuracy": 0.77, "tau_mean": {"random": MIN_TAU_RANDOM}}
    assert verdict(at_bar, True) == (False, True)  # a tie with the baseline does not beat it; tau at the bar passes
    assert verdict({**row, "tau_mean": {"random": None}}, True) == (False, False)  # no tau measured: not met


def test_policy_task_rows_name_the_tasks_where_v4_lost_to_the_reference():
    v4 = GRID.parent / "head-candidate-v4" / "uniform"
    rows, worse = policy_task_rows([v4 / f"report-policy-s2-{n}" / "report.json" for n in (150, 500)])
    assert worse == ["assembly-v3", "door-open-v3", "plate-slide-v3", "window-open-v3"]
    assert "| window-open-v3 | steps500 | **0.603 (0.859)** | **+0.117 (+0.075)** |" in rows
    assert len(rows) == 2 + 2 * 8  # every grid task at both lengths
    assert policy_task_rows(list(REFERENCE))[1] == []  # against itself, worse nowhere

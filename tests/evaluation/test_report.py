"""report.md is well-formed Markdown: every table has one column count, and the model line names the model."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from rewarding_dino_gym.evaluation.report import model_line, table_head, write_report

ROOT = Path(__file__).resolve().parents[2]
SHIPPED_REPORT = ROOT / "weights" / "rdino-surrogate-v2-s16d4-64m02-24task" / "report.json"
UNESCAPED_BAR = re.compile(r"(?<!\\)\|")


def cells(row: str) -> list[str]:
    """A table row's cells (``\\|`` is a bar inside a cell)."""
    parts = UNESCAPED_BAR.split(row.strip())
    return parts[1:-1] if row.strip().startswith("|") and row.strip().endswith("|") else parts


def tables(markdown: str) -> list[list[str]]:
    """The Markdown's tables: runs of consecutive lines that start with ``|``."""
    found: list[list[str]] = []
    previous = False
    for line in markdown.splitlines():
        row = line.lstrip().startswith("|")
        if row and previous:
            found[-1].append(line)
        elif row:
            found.append([line])
        previous = row
    return found


def full_report() -> dict[str, Any]:
    """A shipped head's report.json with every optional section present (saved-policy states, prompt
    paraphrases), so every table write_report can write is written."""
    report = json.loads(SHIPPED_REPORT.read_text())
    report["overall"]["policy_states"] = {"pairs": 120, "accuracy": 0.7, "tau_mean": 0.3, "overrating": 0.05}
    report["calibration"]["policy_states"] = {"temperature": 0.01, "isotonic": 0.02, "pairs": 120}
    task = report["tasks"][0]
    task["policy_states"] = {"frames": 40, "pairs": 120, "accuracy": 0.7, "overrating": 0.05,
                             "baselines": {"policy_kind": 0.5, "step_index": 0.6, "policy_then_step": 0.6}}
    task["tau_mean"]["policy"] = 0.3
    assert report["prompt_generalisation"]
    return report


def test_every_table_has_one_column_count(tmp_path):
    text = write_report(full_report(), tmp_path).read_text()
    found = tables(text)
    assert len(found) >= 5  # the informative figures, per task, calibration, paraphrases, saved-policy states
    for table in found:
        counts = [len(cells(row)) for row in table]
        assert len(set(counts)) == 1, f"rows with {counts} cells:\n" + "\n".join(table)
        assert re.fullmatch(r"\|(---\|)+", table[1]), table[:2]
    assert "| \\|dr\\| bin |" in text


def test_tables_render_as_tables(tmp_path):
    markdown = pytest.importorskip("markdown")
    text = write_report(full_report(), tmp_path).read_text()
    html = markdown.markdown(text, extensions=["tables"])
    assert "<p>|" not in html and "\n|" not in html  # no table left as text
    assert html.count("<table>") == len(tables(text))
    assert "<th>|dr| bin</th>" in html


def test_the_model_line_names_the_model(tmp_path):
    report = full_report()
    head = tmp_path / "my-head"
    head.mkdir()
    assert report["model"] == "."  # a published head's report: the model is the report's own folder
    text = write_report(report, head).read_text()
    assert "- model: `my-head` (the folder of this report)" in text.splitlines()
    assert "- model: `.`" not in text
    assert model_line({"model": "../run/best"}, head) == "- model: `../run/best`"
    assert model_line({"model": "user/repo"}, head) == "- model: `user/repo`"


def test_table_head_escapes_bars_in_names():
    assert table_head("|dr| bin", "pairs") == ["| \\|dr\\| bin | pairs |", "|---|---|"]

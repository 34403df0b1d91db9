"""research/results: what the READMEs and records name exists, and nothing names a machine's absolute path."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from rewarding_dino_gym.hub.publish import absolute_paths

ROOT = Path(__file__).resolve().parents[2]
RESEARCH = ROOT / "research"
RESULTS = RESEARCH / "results"
# where rl-grid/README.md speaks of checkouts of the grid's fixed commits, which predate research/: their runner
# is still examples/rl_grid.py there
OLD_CHECKOUT = re.compile(r"\(cd \.\./grid|that commit's name for|inside them the runner is still")


def test_committed_results_name_no_absolute_path():
    for root in (RESULTS, ROOT / "benchmarks"):
        for f in sorted(root.rglob("*.json")):
            assert absolute_paths(json.loads(f.read_text())) == [], f
    for z in sorted(RESULTS.rglob("*.zip")):  # SB3 checkpoints: their settings
        assert absolute_paths(json.loads(zipfile.ZipFile(z).read("data"))) == [], z


def readmes() -> list[Path]:
    return [RESEARCH / "README.md", *sorted(RESULTS.rglob("README.md"))]


def test_every_results_folder_with_a_figure_or_run_has_a_readme():
    """Each folder of figures or run CSVs is described by a README in it or above it within its result; a figure
    directly in results/ (the pooled table's) by results/README.md, which no result's folder may lean on."""
    for folder in sorted({p.parent for p in RESULTS.rglob("*") if p.suffix in (".png", ".csv")}):
        above = [folder, *folder.parents][: max(1, len(folder.relative_to(RESULTS).parts))]
        assert any((d / "README.md").is_file() for d in above), folder


def test_the_readmes_commands_name_modules_and_files_that_exist():
    """``python -m research.<name>`` names a module of the package, every ``research/...`` path is there, and no
    command still runs a research script from examples/ (but in the grid's old checkouts, which predate it)."""
    for readme in readmes():
        for line in readme.read_text().splitlines():
            for name in re.findall(r"python -m (research\.[\w.]+)", line):
                assert importlib.util.find_spec(name) is not None, (readme, name)
            for path in re.findall(r"\bresearch/[\w./-]*\w", line):
                if "<" not in path and "*" not in path:
                    assert (ROOT / path).exists() or (ROOT / path).parent.is_dir(), (readme, path)
            if not OLD_CHECKOUT.search(line):
                assert not re.search(r"examples/(results|train_ppo|rl_grid|plot_rl|phi_probe|pair_kinds|"
                                     r"tau_ceiling|action_repeat_probe|pick_cube_views)\b", line), (readme, line)


def test_the_research_scripts_load_each_other_as_modules_never_by_path():
    for script in sorted(RESEARCH.rglob("*.py")):
        text = script.read_text()
        assert "spec_from_file_location" not in text and "sys.path" not in text, script


def test_policy_records_point_at_the_committed_checkpoints():
    """A dataset's policy records its checkpoint relative to the dataset folder it was collected into
    (``runs/policy-eval-s2-*``, as the README's command makes it), with the file's sha256."""
    for ds in sorted(RESULTS.rglob("policy-states-s2/*/dataset.json")):
        policies = [p for ps in json.loads(ds.read_text())["policies"].values() for p in ps]
        assert len(policies) > 8
        for p in policies:
            ref = p["ref"].removeprefix("sb3:PPO:")
            assert (ROOT / "runs" / "policy-eval-s2-150" / ref).resolve() == (
                RESULTS / "rl-grid" / "checkpoints" / p["file"]).resolve(), (ds, ref)
            assert (RESULTS / "rl-grid" / "checkpoints" / p["file"]).is_file()


@pytest.mark.parametrize("name", sorted(p.stem for p in RESEARCH.glob("*.py") if p.stem != "__init__"))
def test_every_research_script_runs_as_a_module_of_the_package(name):
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    out = subprocess.run([sys.executable, "-m", f"research.{name}", "--help"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "usage:" in out.stdout, out.stderr[-2000:]

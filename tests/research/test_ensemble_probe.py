"""research.ensemble_probe: two heads' probes of the same states joined step by step, and the ensembles scored."""

from __future__ import annotations

import csv
import gzip
from pathlib import Path

import numpy as np
import pytest

from research import ensemble_probe

FIELDS = ["run", "task", "checkpoint_steps", "policy", "seed", "step", "phi", "reward", "success"]


def traces(path: Path, phi: list[float], reward: list[float], policy: str = "deterministic") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(path, "wt", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for i, (p, r) in enumerate(zip(phi, reward)):
            w.writerow({"run": "t_shaped_s0_x10", "task": "t", "checkpoint_steps": 1, "policy": policy, "seed": 7,
                        "step": i, "phi": p, "reward": r, "success": int(r >= 10)})
    return path


def test_each_head_has_a_false_top_the_other_lacks_and_their_minimum_has_neither(tmp_path):
    reward = [0.5, 1.0, 2.0, 3.0, 4.0, 8.0]
    a = traces(tmp_path / "a" / "traces.csv.gz", [0.1, 0.95, 0.3, 0.4, 0.5, 0.95], reward)  # a's top at step 1
    b = traces(tmp_path / "b" / "traces.csv.gz", [0.1, 0.2, 0.3, 0.95, 0.5, 0.92], reward)  # b's top at step 3
    lines, data = ensemble_probe.table([(a, b)], ("a", "b"), [0.0, 1.0])
    m = data["pooled"]
    assert m["a"]["false_top_share"] == pytest.approx(1 / 6) and m["b"]["false_top_share"] == pytest.approx(1 / 6)
    for k in ("ensemble k=0", "ensemble k=1"):  # neither false top survives; the true one (step 5, reward 8) does
        assert m[k]["false_top_share"] == 0.0 and m[k]["top_share"] == pytest.approx(1 / 6)
    assert m["ensemble k=1"]["rho_before_success"] > max(m["a"]["rho_before_success"], m["b"]["rho_before_success"])
    assert len(lines) == 4  # header, rule, the run, pooled


def test_probes_of_other_states_are_refused(tmp_path):
    a = traces(tmp_path / "a" / "traces.csv.gz", [0.1, 0.2], [1.0, 2.0])
    b = traces(tmp_path / "b" / "traces.csv.gz", [0.1, 0.2], [1.0, 2.5])
    with pytest.raises(ValueError, match="disagree on the reward"):
        ensemble_probe.joined(a, b)
    c = traces(tmp_path / "c" / "traces.csv.gz", [0.1], [1.0], policy="stochastic")
    with pytest.raises(ValueError, match="share no deterministic step"):
        ensemble_probe.joined(a, c)
    assert np.isnan(ensemble_probe.metrics([{"run": "r", "seed": "0", "step": "0", "reward": "1", "success": "0"}],
                                           np.array([0.5]))["rho_before_success"])

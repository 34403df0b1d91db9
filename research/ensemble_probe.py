"""An ensemble of two heads, scored offline on the states PPO policies visited: does combining them remove the
false tops each head's own runs stopped at?

The φ probes (:mod:`research.phi_probe`) rolled out a learned run's last policy and recorded, per step, the
potential a head gives the state and the analytic reward. The policy acts on the state, never on φ, so probing one
run's policy with two heads (``--weights``) visits the same states: here the two traces are joined step by step
(the rewards must agree), and each ensemble ``mean - k * std`` of the two normalised potentials (what
:class:`rewarding_dino_gym.model.ensemble.EnsembleHead` computes) is scored as the probes score one head:

* **top share**: the share of steps at the potential's top (φ ≥ 0.9);
* **false tops**: the share of steps at the top while the analytic reward is below half its maximum (< 5 of 10),
  the states where the grids' failed runs stopped;
* **ρ before success**: Spearman's ρ of φ with the reward within each episode, up to its first success.

  python -m research.ensemble_probe --pair A_TRACES B_TRACES [--pair ...] --names grid v4 --out DIR
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

TOP, HALF_REWARD = 0.9, 5.0
KEY = ("run", "policy", "seed", "step")


def read_traces(path: Path, policy: str = "deterministic") -> dict[tuple, dict]:
    """A probe's ``traces.csv.gz`` rows of one kind of episode, by (run, policy, seed, step)."""
    with gzip.open(path, "rt", newline="") as f:
        return {tuple(r[k] for k in KEY): r for r in csv.DictReader(f) if r["policy"] == policy}


def joined(a: Path, b: Path) -> list[tuple[dict, float, float]]:
    """The steps both probes hold: ``(row, phi_a, phi_b)``; the rewards must agree (the same states)."""
    ta, tb = read_traces(a), read_traces(b)
    both = sorted(set(ta) & set(tb), key=lambda k: (k[0], k[2], int(k[3])))
    out = []
    for k in both:
        if abs(float(ta[k]["reward"]) - float(tb[k]["reward"])) > 1e-4:
            raise ValueError(f"{a} and {b} disagree on the reward at {k}: not the same states")
        out.append((ta[k], float(ta[k]["phi"]), float(tb[k]["phi"])))
    if not out:
        raise ValueError(f"{a} and {b} share no deterministic step")
    return out


def metrics(rows: list[dict], phi: np.ndarray) -> dict[str, float]:
    """Top share, false-top share and mean ρ before success of the potential ``phi`` over ``rows``."""
    reward = np.array([float(r["reward"]) for r in rows])
    top = phi >= TOP
    rhos = []
    episodes: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        episodes.setdefault((r["run"], r["seed"]), []).append(i)
    for idx in episodes.values():
        idx = sorted(idx, key=lambda i: int(rows[i]["step"]))
        first = next((j for j, i in enumerate(idx) if rows[i]["success"] in ("1", "1.0", "True")), len(idx))
        part = idx[: max(first, 3)]
        if np.ptp(reward[part]) > 0 and np.ptp(phi[part]) > 0:
            rhos.append(spearmanr(phi[part], reward[part]).statistic)
    return {"top_share": float(top.mean()), "false_top_share": float((top & (reward < HALF_REWARD)).mean()),
            "rho_before_success": float(np.mean(rhos)) if rhos else float("nan"), "steps": int(len(rows))}


def table(pairs: list[tuple[Path, Path]], names: tuple[str, str], ks: list[float]) -> tuple[list[str], dict]:
    """Per run and pooled: each head alone and each ensemble ``mean - k * std``."""
    arms = [names[0], names[1], *(f"ensemble k={k:g}" for k in ks)]
    per_run: dict[str, dict[str, dict[str, float]]] = {}
    pooled_rows: list[dict] = []
    pooled: dict[str, list[np.ndarray]] = {a: [] for a in arms}
    for a, b in pairs:
        steps = joined(a, b)
        for run in sorted({r["run"] for r, _, _ in steps}):
            sel = [(r, pa, pb) for r, pa, pb in steps if r["run"] == run]
            rows = [r for r, _, _ in sel]
            pa, pb = np.array([x[1] for x in sel]), np.array([x[2] for x in sel])
            phis = {names[0]: pa, names[1]: pb, **{f"ensemble k={k:g}": (pa + pb) / 2 - k * np.abs(pa - pb) / 2
                                                    for k in ks}}
            per_run[f"{run} ({a.parent.name})"] = {arm: metrics(rows, p) for arm, p in phis.items()}
            pooled_rows += rows
            for arm, p in phis.items():
                pooled[arm].append(p)
    total = {arm: metrics(pooled_rows, np.concatenate(ps)) for arm, ps in pooled.items()}
    head = "| run (probe) | " + " | ".join(arms) + " |"
    lines = [head, "|---|" + "---|" * len(arms)]
    for run, m in [*per_run.items(), ("**pooled**", total)]:
        cells = [f"{m[a]['top_share']:.2f} / {m[a]['false_top_share']:.2f} / {m[a]['rho_before_success']:+.2f}"
                 for a in arms]
        lines.append(f"| {run} | " + " | ".join(cells) + " |")
    return lines, {"per_run": per_run, "pooled": total}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pair", nargs=2, type=Path, action="append", required=True, metavar=("A", "B"),
                    help="two probes' traces.csv.gz of the same runs' policies: head A's, head B's")
    ap.add_argument("--names", nargs=2, default=("A", "B"), help="the two heads' names, for the table")
    ap.add_argument("--k", nargs="+", type=float, default=[0.0, 0.5, 1.0], help="the ensembles' pessimism k")
    ap.add_argument("--out", type=Path, required=True, help="writes ensemble_probe.md and .json here")
    a = ap.parse_args(argv)
    lines, data = table([tuple(p) for p in a.pair], tuple(a.names), a.k)
    a.out.mkdir(parents=True, exist_ok=True)
    legend = (f"Cells: share of deterministic steps at the top (φ ≥ {TOP}) / share at the top with the analytic "
              f"reward below {HALF_REWARD:g} (false tops) / mean Spearman ρ of φ with the reward before success.")
    text = "\n".join([*lines, "", legend])
    (a.out / "ensemble_probe.md").write_text(text + "\n")
    (a.out / "ensemble_probe.json").write_text(json.dumps(data, indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()

"""Why does a learned potential agree or disagree with the analytic reward on a trained policy's own episodes?

The RL grid's diagnostics (``<run>_diagnostics.csv``) give one number per rollout, the per-episode Spearman of φ
with the analytic reward. This probe rolls a grid run's checkpointed PPO policy out again through the same
registered shaped id and head (``gym.make_vec``, one encoder pass per step), stochastically (as PPO trains) and
deterministically (as it is evaluated), and breaks that number down per episode:

* by what Meta-World's reward is made of (``info``): the object's progress (``in_place_reward``,
  ``-obj_to_target``), the reach (minus the hand's distance to the first object, from the observation), the grasp;
* by phase: before and after the first success;
* by where φ is high: the share of steps with φ ≥ 0.9 (φ is the head's score normalised so that its validation
  scores' 5th/95th percentiles are 0 and 1: φ ≥ 0.9 is the head's "nearly done") and the analytic reward there.
  A policy that sits at φ ≈ 1 where the reward is low has found states the head overrates.

    MUJOCO_GL=egl python -m research.phi_probe --results research/results/rl-grid \
        --runs window-close-v3_shaped_s0_x10 faucet-close-v3_shaped_s0_x10 --episodes 3 \
        --out research/results/rl-grid/phi_probe

Writes ``<out>/traces.csv.gz`` (the raw record: one row per step of every episode, appended after each run, so a
crash loses no finished run), and from it ``<out>/phi_probe.md`` (a table per run and policy) and
``<out>/phi_probe.png`` (φ and the reward along one stochastic episode of each run) and
``<out>/phi_probe_episodes.md`` (the same columns per episode). ``--from-traces`` regenerates these from the traces
alone; ``--resume`` adds the runs a traces file lacks (a probe in parts). Episodes run the full time limit (500
steps), as the training episodes the diagnostics summarise do (success does not end a Meta-World episode).

``--weights HEAD`` scores the runs' policies with another head than their own (recorded in ``<out>/probe.json``).
The policy acts on the state, never on φ, and its sampling is seeded, so the states are the same as under the
run's own head: with ``--against OWN_OUT ...`` (probes with each run's own head) ``<out>/phi_probe_heads.md`` sets
the two heads' φ side by side on those states. It tells whether a policy that stalled under one head's φ would
have been paid to go on by another's.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from rewarding_dino_gym.shaping.diagnostics import spearman

SEED0 = 50_000  # episode layouts apart from the grid's training (seed + i) and evaluation seeds
SIGNALS = ("phi", "reward", "in_place", "obj_to_target", "tcp_to_obj", "grasp", "success")
TRACE_FIELDS = ("run", "task", "checkpoint_steps", "policy", "seed", "step", *SIGNALS)
PHI_HIGH = 0.9  # within 0.1 of the head's validation 95th percentile
REWARD_MAX = 10.0  # Meta-World v3 rewards lie in [0, 10]
# the grid's results by default, found from this file so that the probe runs from any working directory
RESULTS = Path(__file__).resolve().parent / "results" / "rl-grid"


def rollouts(model: Any, envs: gym.vector.VectorEnv, seed: int, deterministic: bool,
             max_steps: int | None = None) -> list[dict[str, np.ndarray]]:
    """One full episode of ``model`` in each sub-env of ``envs`` (sub-env i reset with ``seed + i``), or its first
    ``max_steps``: per step φ, the analytic reward and its components. Meta-World episodes all last the time
    limit, so they end together."""
    obs, _ = envs.reset(seed=seed)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in SIGNALS}
    nan = np.full(envs.num_envs, math.nan)
    done = np.zeros(envs.num_envs, dtype=bool)
    bar = tqdm(desc=f"{'deterministic' if deterministic else 'stochastic'} steps", leave=False)
    while not done.any() and (max_steps is None or bar.n < max_steps):
        bar.update()
        action, _ = model.predict(obs, deterministic=deterministic)
        obs, _, term, trunc, info = envs.step(action)
        done = term | trunc
        rec["phi"].append(info["rdino/potential"])
        rec["reward"].append(info["original_env_rew"])
        rec["in_place"].append(info.get("in_place_reward", nan))
        rec["obj_to_target"].append(info.get("obj_to_target", nan))
        rec["tcp_to_obj"].append(np.linalg.norm(obs[:, 0:3] - obs[:, 4:7], axis=1))  # hand to the first object
        rec["grasp"].append(info.get("grasp_reward", nan))
        rec["success"].append(info.get("success", np.zeros(envs.num_envs)))
    bar.close()
    if done.any() and not done.all():
        raise RuntimeError(f"sub-envs ended at different steps ({done.astype(int).tolist()}): the probe expects "
                           "episodes of the time limit's length")
    stacked = {k: np.asarray(v, dtype=np.float64) for k, v in rec.items()}  # (steps, num_envs)
    return [{k: v[:, i] for k, v in stacked.items()} for i in range(envs.num_envs)]


def episode_summary(ep: dict[str, np.ndarray]) -> dict[str, float]:
    """Spearman of φ with the reward and with each component, over the episode and by phase; where φ is high."""
    phi, reward, hit = ep["phi"], ep["reward"], np.flatnonzero(ep["success"] > 0)
    first = int(hit[0]) if len(hit) else len(phi)
    high = phi >= PHI_HIGH
    return {"steps": float(len(phi)), "first_success": float(first) if len(hit) else math.nan,
            "success_share": float(ep["success"].mean()),
            "rho_reward": spearman(phi, reward),
            "rho_in_place": spearman(phi, ep["in_place"]),
            "rho_neg_obj_to_target": spearman(phi, -ep["obj_to_target"]),
            "rho_neg_tcp_to_obj": spearman(phi, -ep["tcp_to_obj"]),
            "rho_grasp": spearman(phi, ep["grasp"]),
            "rho_reward_before_success": spearman(phi[:first], reward[:first]),
            "rho_reward_after_success": spearman(phi[first:], reward[first:]),
            "phi_high_share": float(high.mean()),
            "reward_at_phi_high": float(np.median(reward[high])) if high.any() else math.nan,
            "reward_max": float(reward.max()), "phi_max": float(phi.max())}


def probe_run(run: str, results: Path, episodes: int, max_steps: int | None = None,
              seed: int = SEED0, weights: str | None = None) -> list[dict[str, Any]]:
    """Roll out a grid run's checkpoint ``episodes`` times per policy kind (episode i on layout ``seed + i``); the
    rows of its trace. φ comes from ``weights`` (a shipped name or a head folder) where given, from the run's own
    head otherwise: the policy acts on the state, not on φ, and its sampling is seeded with ``seed``, so two probes
    of a run with two heads score the same states."""
    from stable_baselines3 import PPO

    from rewarding_dino_gym.hub.registry import shipped_or_path
    from rewarding_dino_gym.registration import env_id

    settings = json.loads((results / f"{run}.json").read_text())
    if not settings["mode"].startswith("shaped"):
        raise ValueError(f"run {run!r} has mode {settings['mode']!r}: the probe reads a learned potential, so pass "
                         "a shaped run (e.g. window-close-v3_shaped_s0_x10)")
    ckpt = results / "checkpoints" / f"{run}.zip"
    if not ckpt.is_file():
        raise FileNotFoundError(f"no checkpoint {ckpt}: save the run's checkpoint first "
                                "(python -m research.rl_grid --save-partial RUN)")
    with open(results / f"{run}.csv", newline="") as f:
        steps = int(list(csv.DictReader(f))[-1]["steps"])  # the checkpoint is written with the last row
    model = PPO.load(ckpt, device="cpu")
    head = shipped_or_path(weights or settings["weights"])  # the grid's settings name a shipped head by name
    # the batched drop-in path (one encoder pass per vector step), as the grid's runs were trained through
    envs = gym.make_vec(env_id(settings["task"]), num_envs=episodes, head=head, scale=settings["scale"],
                        prompt=settings["prompt"])
    rows: list[dict[str, Any]] = []
    try:
        for policy in ("stochastic", "deterministic"):
            model.set_random_seed(seed)  # the stochastic policy's samples repeat, whichever head scores them
            for i, ep in enumerate(rollouts(model, envs, seed, policy == "deterministic", max_steps)):
                for t in range(len(ep["phi"])):
                    rows.append({"run": run, "task": settings["task"], "checkpoint_steps": steps, "policy": policy,
                                 "seed": seed + i, "step": t, **{k: f"{ep[k][t]:.5g}" for k in SIGNALS}})
    finally:
        envs.close()
    return rows


def append_traces(path: Path, rows: list[dict[str, Any]]) -> None:
    new = not path.exists()
    with gzip.open(path, "at", newline="") as f:  # a gzip member per run: readable whole, crash-safe per run
        w = csv.DictWriter(f, fieldnames=list(TRACE_FIELDS))
        if new:
            w.writeheader()
        w.writerows(rows)


def read_traces(path: Path) -> list[dict[str, Any]]:
    """The traces file as runs, in file order: ``{"run", "task", "checkpoint_steps", "episodes": [{"policy",
    "seed", "trace": {signal: array}}]}``."""
    with gzip.open(path, "rt", newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} holds no trace rows")
    runs: dict[str, dict[str, Any]] = {}
    for r in rows:
        p = runs.setdefault(r["run"], {"run": r["run"], "task": r["task"],
                                       "checkpoint_steps": int(r["checkpoint_steps"]), "episodes": {}})
        ep = p["episodes"].setdefault((r["policy"], int(r["seed"])), {k: [] for k in SIGNALS})
        for k in SIGNALS:
            ep[k].append(float(r[k]))
    return [{**p, "episodes": [{"policy": pol, "seed": seed, "trace": {k: np.asarray(v) for k, v in tr.items()}}
                               for (pol, seed), tr in p["episodes"].items()]} for p in runs.values()]


COLUMNS = ("rho_reward", "rho_in_place", "rho_neg_tcp_to_obj", "rho_reward_before_success",
           "rho_reward_after_success", "phi_high_share", "reward_at_phi_high", "reward_max", "success_share")
HEADERS = ("ρ(φ, reward)", "ρ(φ, in_place)", "ρ(φ, −hand-object)", "ρ before success", "ρ after success",
           "share φ ≥ 0.9", "reward where φ ≥ 0.9", "reward max", "success share")


def table(probes: list[dict[str, Any]]) -> str:
    """Per run and policy kind: the mean over episodes of each column (NaNs skipped; "-": none defined)."""
    lines = ["| run | policy | episodes | " + " | ".join(HEADERS) + " |", "|" + "---|" * (3 + len(COLUMNS))]
    for p in probes:
        for policy in ("stochastic", "deterministic"):
            eps = [episode_summary(e["trace"]) for e in p["episodes"] if e["policy"] == policy]
            cells = []
            for c in COLUMNS:
                v = [e[c] for e in eps if np.isfinite(e[c])]
                cells.append(f"{np.mean(v):.2f}" if v else "-")
            lines.append(f"| {p['run']} ({p['checkpoint_steps'] // 1000}k) | {policy} | {len(eps)} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


def episode_table(probes: list[dict[str, Any]]) -> str:
    """One row per episode: where a run's mean hides a mix (episodes that succeed and episodes that stall)."""
    cols = ("first_success", *COLUMNS)
    lines = ["| run | policy | seed | first success | " + " | ".join(HEADERS) + " |", "|" + "---|" * (4 + len(COLUMNS))]
    for p in probes:
        for e in sorted(p["episodes"], key=lambda e: (e["policy"] != "stochastic", e["seed"])):
            s = episode_summary(e["trace"])
            cells = [f"{s[c]:.0f}" if c == "first_success" else f"{s[c]:.2f}" if np.isfinite(s[c]) else "-"
                     for c in cols]
            lines.append(f"| {p['run']} ({p['checkpoint_steps'] // 1000}k) | {e['policy']} | {e['seed']} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(probes: list[dict[str, Any]], path: Path) -> None:
    """φ and the analytic reward / 10 (Meta-World's range) along each run's stochastic episode with the most
    success steps (the first on a tie); success steps shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(4, len(probes))
    rows = math.ceil(len(probes) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax, p in zip(axes.flat, probes):
        tr = max((e["trace"] for e in p["episodes"] if e["policy"] == "stochastic"), key=lambda t: t["success"].sum())
        ax.plot(tr["phi"], lw=1.0, label="φ (learned, head's p5..p95 = 0..1)")
        ax.plot(tr["reward"] / REWARD_MAX, lw=1.2, label="analytic reward / 10")
        ax.fill_between(np.arange(len(tr["success"])), 0, 1, where=tr["success"] > 0, color="g", alpha=0.12,
                        transform=ax.get_xaxis_transform(), label="success")
        ax.axhline(PHI_HIGH, color="grey", ls=":", lw=0.8)
        ax.set_title(f"{p['task']} ({p['checkpoint_steps'] // 1000}k)", fontsize=9)
        ax.set_xlabel("step")
    for ax in list(axes.flat)[len(probes):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("Learned potential vs analytic reward on the trained policy's own episode (stochastic policy, its "
                 "most successful episode; surrogate encoder, not DINOv3)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def head_pairs(probes: list[dict[str, Any]], against: list[dict[str, Any]]) -> str:
    """This probe's φ beside another probe's (another head) on the episodes of the same run, policy kind and layout
    whose reward traces are equal, step for step: the same states, scored by two heads. Per run and policy kind,
    the episode means of where φ is high and of its rank correlation with the reward, under each head."""
    other = {(p["run"], e["policy"], e["seed"]): e["trace"] for p in against for e in p["episodes"]}
    cols = ("phi_high_share", "reward_at_phi_high", "rho_reward", "rho_reward_before_success")
    names = ("share φ ≥ 0.9", "reward where φ ≥ 0.9", "ρ(φ, reward)", "ρ before success")
    lines = ["| run | policy | same-state episodes | " + " | ".join(f"{n}: here / there" for n in names) + " |",
             "|" + "---|" * (3 + len(cols))]
    for p in probes:
        for policy in ("stochastic", "deterministic"):
            pairs = [(e["trace"], o) for e in p["episodes"] if e["policy"] == policy
                     and (o := other.get((p["run"], policy, e["seed"]))) is not None
                     and np.array_equal(e["trace"]["reward"], o["reward"])]
            if not pairs:
                continue
            sums = [(episode_summary(a), episode_summary(b)) for a, b in pairs]
            cells = []
            for c in cols:
                here, there = ([s[k][c] for s in sums if np.isfinite(s[k][c])] for k in (0, 1))
                cells.append(" / ".join(f"{np.mean(v):.2f}" if v else "-" for v in (here, there)))
            lines.append(f"| {p['run']} ({p['checkpoint_steps'] // 1000}k) | {policy} | {len(pairs)} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


def report(traces: Path, out: Path, against: list[Path] | None = None) -> str:
    probes = read_traces(traces)
    md = table(probes)
    (out / "phi_probe.md").write_text(md + "\n")
    if against:
        others = [p for folder in against for p in read_traces(folder / "traces.csv.gz")]
        (out / "phi_probe_heads.md").write_text(head_pairs(probes, others) + "\n")
    (out / "phi_probe_episodes.md").write_text(episode_table(probes) + "\n")
    plot(probes, out / "phi_probe.png")
    return md


def probed_runs(traces: Path, episodes: int, seed: int) -> set[str]:
    """The runs already in ``traces``, after checking they were probed with these episodes (so one file's runs
    compare like with like)."""
    want = sorted((pol, seed + i) for pol in ("stochastic", "deterministic") for i in range(episodes))
    probes = read_traces(traces)
    for p in probes:
        have = sorted((e["policy"], e["seed"]) for e in p["episodes"])
        if have != want:
            raise ValueError(f"{traces} probed {p['run']} on episodes {have}, not the {want} of --episodes "
                             f"{episodes} --seed {seed}; pass the settings it was made with, or another --out")
    return {p["run"] for p in probes}


def record_head(path: Path, weights: str | None) -> None:
    """Write which head scores the probe (None: each run's own), or check it against an earlier part's record, so
    that one traces file never mixes two heads' φ."""
    had = json.loads(path.read_text())["weights"] if path.is_file() else weights
    if had != weights:
        raise ValueError(f"{path.parent} was probed with --weights {had}, not {weights}: pass the same --weights, "
                         "or another --out")
    path.write_text(json.dumps({"weights": weights}) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, default=RESULTS,
                    help="the grid's results: <run>.json settings, <run>.csv, checkpoints/<run>.zip")
    ap.add_argument("--runs", nargs="+", help="shaped runs, e.g. window-close-v3_shaped_s0_x10")
    ap.add_argument("--episodes", type=int, default=3, help="episodes per policy kind (stochastic, deterministic)")
    ap.add_argument("--seed", type=int, default=SEED0, help="episode i of each policy kind runs on layout seed + i "
                    f"(default {SEED0}: layouts no grid run trained or was evaluated on; 0: PPO's training seeds)")
    ap.add_argument("--max-steps", type=int, default=None, help="cut episodes short (default: the time limit)")
    ap.add_argument("--from-traces", action="store_true", help="only regenerate the table and figure from "
                    "<out>/traces.csv.gz")
    ap.add_argument("--resume", action="store_true", help="add to an existing <out>/traces.csv.gz: probe only "
                    "the --runs it lacks (a probe in parts, or one that was stopped), with the same episodes")
    ap.add_argument("--weights", default=None, help="score with this head (a shipped name or a head folder) "
                    "instead of each run's own; recorded in <out>/probe.json")
    ap.add_argument("--against", type=Path, nargs="+", default=None, metavar="OUT", help="other probes' --out, of "
                    "the same runs with another head: also write <out>/phi_probe_heads.md, both heads on the same "
                    "states")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    if a.episodes < 1 or (a.max_steps is not None and a.max_steps < 3):
        ap.error(f"--episodes {a.episodes} / --max-steps {a.max_steps}: need at least 1 episode and 3 steps")
    if not a.from_traces and not a.runs:
        ap.error("pass --runs RUN [RUN ...] to probe, or --from-traces to regenerate from an earlier probe")
    traces = a.out / "traces.csv.gz"
    if not a.from_traces:
        a.out.mkdir(parents=True, exist_ok=True)
        done: set[str] = set()
        if traces.exists():
            if not a.resume:
                raise FileExistsError(f"{traces} exists: pass another --out, --resume to add runs to it, or "
                                      "--from-traces to report on it")
            done = probed_runs(traces, a.episodes, a.seed)
        record_head(a.out / "probe.json", a.weights)
        for run in tqdm([r for r in a.runs if r not in done], desc="runs"):
            append_traces(traces, probe_run(run, a.results, a.episodes, a.max_steps, a.seed, a.weights))
    print(report(traces, a.out, a.against))


if __name__ == "__main__":
    main()

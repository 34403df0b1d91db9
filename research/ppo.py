"""The RL grids' PPO runner: SB3 PPO (default hyperparameters) on a Meta-World task (or pick-cube, or a task file)
with one of four reward modes. (The short version a user copies is ``examples/sb3_ppo.py``.)

Reward modes (ids for Meta-World tasks; pick-cube's are RewardingDINO/pick-cube-sparse-v0, FrankaPickCube-v0, ...):
  sparse           the binary success                               RewardingDINO/<task>-sparse-v3
  dense            the env's analytic dense reward                  Meta-World/MT1, RewardingDINO/FrankaPickCube-v0
  shaped           success + PBRS with the learned reward model     RewardingDINO/<task>-v3 (weights=...)
  shaped-analytic  success + PBRS with phi = the analytic reward,   RewardingDINO/<task>-v3 (potential="analytic")
                   normalised to [0, 1]

Every --eval-freq steps: --eval-episodes deterministic rollouts on a separate env; a rollout counts as solved if
`success` occurs at any step. Training stops once all evaluation rollouts are solved. Logs: TensorBoard (SB3), a
CSV of evaluations in --out and, for the shaped modes, a CSV of on-policy shaping diagnostics per rollout
(rdino/phi_mean, phi_std, phi_spearman against the analytic reward; see rewarding_dino_gym.shaping.diagnostics).

With --n-envs N the run steps N envs and PPO's rollout is --n-steps // N steps per env, so each update sees the
same number of samples as the single-env run. --vec-env make_vec (default) is the drop-in path a user takes:
`gym.make_vec` of the registered id (the learned potential scores all N sub-envs in one encoder pass;
--vector-strategy async steps and renders them in worker processes), seen by SB3 through
`rewarding_dino_gym.shaping.sb3.SB3VecEnv`; sub-env i of seed s follows seed s + i. --vec-env dummy|subproc build SB3's
own VecEnvs of single envs (the earlier runs in research/results used them).

Runs resume: a checkpoint (SB3 zip) is written at every evaluation; the same command continues from the last
one, appending to the CSVs (the rollout in progress when it stopped is redone; env seeds restart).

Every run writes its settings beside its CSV (``<run>.json``: every flag but --out, a head by its registry name
when it is a shipped one, and the CPU it ran on), and ``--settings FILE`` re-runs a run from that file alone (flags
given beside it override it): the same settings on the same machine give the same CSV, but for its wall-clock
``seconds``. PPO's float sums differ across CPU kinds, so a run repeated on another CPU may diverge: compare seeds,
not single runs.

  python -m research.ppo --task window-close-v3 --mode dense --seed 0 --steps 1000000
  # learned-potential PPO on a 2-core CPU (the cpu-rl preset's head, 8 parallel envs):
  python -m research.ppo --mode shaped --weights runs/cpu-rl/run/best --n-envs 8 --vector-strategy async
  # two learned runs side by side on a 2-core CPU: one torch thread each (--threads 1), or each is several times slower
  # re-run a committed grid run from its settings alone (the step cap of its grid file; the head by registry name)
  python -m research.ppo --settings research/results/rl-grid/window-close-v3_shaped_s2_x10.json
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402

import rewarding_dino_gym  # noqa: E402,F401  (registers RewardingDINO/*)
from rewarding_dino_gym.common.defaults import DEFAULT_SCALE  # noqa: E402
from rewarding_dino_gym.hub.registry import shipped_or_path  # noqa: E402
from rewarding_dino_gym.model.precision import cpu_kind_line  # noqa: E402

MODES = ("sparse", "dense", "shaped", "shaped-analytic")
VEC_ENVS = ("make_vec", "dummy", "subproc")
VECTOR_STRATEGIES = ("sync", "async")
# Settings that may change between a run and its resumption (everything else must match the checkpoint's run);
# the thread count is the machine's, like the CPU: each run's "cpu" line records the count it (last) ran with.
RESUMABLE = ("steps", "out", "threads")
# Recorded in a run's settings, never compared: the machine it (last) ran on.
RECORDED = ("cpu",)


@dataclass
class Args:
    task: str = "window-close-v3"
    task_file: str | None = None  # a TaskSpec JSON (your own env, e.g. examples/robosuite/lift.json); sets task
    mode: str = "dense"
    seed: int = 0
    steps: int = 1_000_000
    eval_freq: int = 50_000
    eval_episodes: int = 10
    scale: float = DEFAULT_SCALE  # shaping scale (shaped modes); the library's default
    weights: str | None = None  # the reward head (shaped mode; the runs' settings' name for it); default: shipped
    prompt: str | None = None
    n_steps: int = 2048  # PPO samples per rollout, over all envs (SB3 default for one env); tiny for smoke tests
    batch_size: int = 64
    n_envs: int = 1
    vec_env: str = "make_vec"
    vector_strategy: str = "sync"  # make_vec with the learned potential: sub-envs in-process or in workers
    resume: bool = True
    threads: int = 0  # torch threads in this process; 0: one for sparse/dense (a 64-unit MLP), all for shaped
    out: Path = Path("runs/ppo")

    def __post_init__(self) -> None:
        if self.task_file:
            from rewarding_dino_gym.tasks.spec import TaskSpec

            self.task = TaskSpec.from_file(self.task_file).name
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}; choose from {MODES}")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"unknown --vec-env {self.vec_env!r}; choose from {VEC_ENVS}")
        if self.vector_strategy not in VECTOR_STRATEGIES:
            raise ValueError(f"unknown --vector-strategy {self.vector_strategy!r}; choose from {VECTOR_STRATEGIES}")
        if self.n_envs < 1 or self.n_steps % self.n_envs:
            raise ValueError(f"--n-steps {self.n_steps} must be a positive multiple of --n-envs {self.n_envs}")

    @property
    def run(self) -> str:
        return f"{self.task}_{self.mode}_s{self.seed}" + (f"_x{self.scale:g}" if self.mode.startswith("shaped") else "")


def make_env(a: Args, seed: int) -> gym.Env:
    from rewarding_dino_gym.registration import env_id

    if a.mode == "sparse":
        return gym.make(env_id(a.task, sparse=True), seed=seed)
    if a.mode == "dense":
        from rewarding_dino_gym.tasks.factory import make_task_env

        return make_task_env(a.task, seed=seed)
    kwargs = {"potential": "analytic"} if a.mode == "shaped-analytic" else {"head": a.weights, "prompt": a.prompt}
    return gym.make(env_id(a.task), seed=seed, scale=a.scale, **kwargs)


def make_drop_in_vec_env(a: Args) -> Any:
    """``gym.make_vec`` of the mode's registered id, as SB3 sees it (SAME_STEP autoreset, episode returns of the
    reward the agent gets). The sub-envs' layouts follow the seeds SB3 passes at reset (PPO's seed + i)."""
    from gymnasium.vector import AutoresetMode
    from stable_baselines3.common.vec_env import VecMonitor

    from rewarding_dino_gym.registration import env_id
    from rewarding_dino_gym.shaping.sb3 import SB3VecEnv

    same_step = AutoresetMode.SAME_STEP
    if a.mode in ("sparse", "dense"):
        envs = gym.make_vec(env_id(a.task, reward=a.mode), num_envs=a.n_envs, vectorization_mode="sync",
                            vector_kwargs={"autoreset_mode": same_step})
    else:
        kwargs = {"potential": "analytic"} if a.mode == "shaped-analytic" else {"head": a.weights,
                                                                                "prompt": a.prompt}
        envs = gym.make_vec(env_id(a.task), num_envs=a.n_envs, scale=a.scale, autoreset_mode=same_step,
                            vector_strategy=a.vector_strategy, **kwargs)
    return VecMonitor(SB3VecEnv(envs))


def make_vec_env(a: Args) -> Any:
    """``a.n_envs`` training envs as an SB3 VecEnv; the learned potential batches them (one encoder pass)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if a.vec_env == "make_vec":
        return make_drop_in_vec_env(a)
    cls = SubprocVecEnv if a.vec_env == "subproc" else DummyVecEnv
    seeds = [a.seed + 1000 * i for i in range(a.n_envs)]  # env i of seed s; n_envs=1 is the single-env run
    if a.mode != "shaped" or a.n_envs == 1:
        return cls([lambda s=s: Monitor(make_env(a, s)) for s in seeds])
    from rewarding_dino_gym.hub.load import model_for_task
    from rewarding_dino_gym.shaping.sb3 import PBRSVecEnvWrapper
    from rewarding_dino_gym.tasks.catalogue import default_prompt
    from rewarding_dino_gym.tasks.factory import make_task_env

    model = model_for_task(a.task, a.weights)
    fns = [lambda s=s: make_task_env(a.task, seed=s) for s in seeds]
    # VecMonitor outside the shaping: episode returns of the reward the agent gets
    return PBRSVecEnvWrapper.from_env_fns(fns, a.n_envs, model, a.prompt or default_prompt(a.task),
                                          scale=a.scale, vec_env_cls=cls, monitor=True)


def evaluate(model, env: gym.Env, episodes: int) -> float:
    """Fraction of deterministic rollouts in which `success` occurs at any step."""
    solved = 0
    for _ in range(episodes):
        obs, _ = env.reset()
        done, success = False, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            success = success or bool(info.get("success", False))
            done = term or trunc or success
        solved += success
    return solved / episodes


def _resume_state(a: Args, csv_path: Path, ckpt: Path, args_path: Path) -> list[dict]:
    """The evaluations of the run so far (empty for a new run); refuses a resumption with other settings."""
    settings = {k: v for k, v in asdict(a).items() if k not in (*RESUMABLE, "resume")}
    record = {**settings, "steps": a.steps, "cpu": cpu_kind_line(probe_libraries=False)}  # --settings re-runs it
    diagnostics = csv_path.with_name(csv_path.stem + "_diagnostics.csv")
    if not (a.resume and ckpt.exists()):
        args_path.write_text(json.dumps(record, indent=1, default=str) + "\n")
        for path in (csv_path, diagnostics):
            path.unlink(missing_ok=True)  # a fresh run does not append to an older run's rows
        return []
    before = json.loads(args_path.read_text()) if args_path.exists() else {}
    # committed settings name a shipped head by its registry name; this checkout passes its path to it
    before["weights"], settings["weights"] = shipped_or_path(before.get("weights")), shipped_or_path(a.weights)
    changed = {k: (before.get(k), v) for k, v in json.loads(json.dumps(settings, default=str)).items()
               if before.get(k) != v and k not in RECORDED}
    if changed:
        raise ValueError(f"cannot resume {ckpt}: settings differ from the checkpoint's run {changed}; use the same "
                         "flags, another --out, or --resume false to start over")
    args_path.write_text(json.dumps({**before, **record}, indent=1, default=str) + "\n")  # this run's steps, CPU
    with open(csv_path, newline="") as f:
        rows = [{**r, "steps": int(r["steps"]), "solved_fraction": float(r["solved_fraction"])}
                for r in csv.DictReader(f)]
    if rows:  # the checkpoint is the last evaluation's: rollouts after it were lost with the process that ran them
        drop_rows_after(diagnostics, rows[-1]["steps"])
    return rows


def drop_rows_after(path: Path, steps: int) -> None:
    """Keep a CSV's rows up to ``steps`` (its ``steps`` column), so that a resumed run's diagnostics continue one
    history instead of repeating the steps between its checkpoint and the interruption. Written beside and
    renamed over: a crash leaves the old file or the new one, never a part."""
    if not path.is_file():
        return
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        fields, rows = reader.fieldnames, list(reader)
    kept = [r for r in rows if int(float(r["steps"])) <= steps]
    if fields is None or len(kept) == len(rows):
        return
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(kept)
    tmp.replace(path)


def train(a: Args) -> list[dict]:
    """Train (or resume) one run; the process's torch thread count is as before when it returns."""
    import torch

    threads = torch.get_num_threads()
    try:
        return _train(a)
    finally:
        torch.set_num_threads(threads)  # a baseline run uses one thread; a caller in this process gets its own back


def _train(a: Args) -> list[dict]:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from rewarding_dino_gym.registration import env_id
    from rewarding_dino_gym.shaping.diagnostics import ShapingDiagnostics

    if a.task_file:
        from rewarding_dino_gym.registration import register_task

        register_task(a.task_file)  # its ids, made like the catalogue's (sub-envs get the spec by value)
    if a.threads < 0:
        raise ValueError(f"--threads {a.threads}: give a positive thread count, or 0 for the default")
    if a.threads or a.mode != "shaped":
        # a 64-unit MLP runs fastest on one thread. Two shaped runs side by side on 2 cores want one each: with
        # two, every op's OpenMP barrier waits on a thread the other run's process has descheduled (the grid's
        # encoder took 5-18x as long for a batch of 16, 2026-12-21; its tokens were the same bits on 1 thread)
        torch.set_num_threads(a.threads or 1)
    run = a.run
    a.out.mkdir(parents=True, exist_ok=True)
    csv_path, ckpt = a.out / f"{run}.csv", a.out / "checkpoints" / f"{run}.zip"
    rows = _resume_state(a, csv_path, ckpt, a.out / f"{run}.json")
    if rows and rows[-1]["solved_fraction"] >= 1.0 or rows and rows[-1]["steps"] >= a.steps:
        print(f"[{run}] already finished at {rows[-1]['steps']} steps", flush=True)
        return rows
    env = make_vec_env(a)
    eval_env = gym.make(env_id(a.task, sparse=True), seed=10_000 + a.seed)
    if rows:
        model = PPO.load(ckpt, env=env, tensorboard_log=str(a.out / "tb"), device="cpu")
        print(f"[{run}] resuming from {ckpt} at {model.num_timesteps} steps", flush=True)
    else:
        model = PPO("MlpPolicy", env, seed=a.seed, n_steps=a.n_steps // a.n_envs, batch_size=a.batch_size,
                    verbose=0, tensorboard_log=str(a.out / "tb"), device="cpu")
    t0 = time.perf_counter() - (float(rows[-1]["seconds"]) if rows else 0.0)

    class Eval(BaseCallback):
        def _init_callback(self) -> None:
            self.next_eval = (self.model.num_timesteps // a.eval_freq + 1) * a.eval_freq

        def _on_step(self) -> bool:
            if self.num_timesteps < self.next_eval:
                return True
            self.next_eval += a.eval_freq
            solved = evaluate(self.model, eval_env, a.eval_episodes)
            rows.append({**{k: str(v) for k, v in asdict(a).items() if k in ("task", "mode", "seed", "scale")},
                         "steps": self.num_timesteps, "solved_fraction": solved,
                         "seconds": round(time.perf_counter() - t0, 1)})
            ckpt.parent.mkdir(exist_ok=True)
            self.model.save(ckpt)  # before the CSV row: a row on disk always has its checkpoint
            with open(csv_path, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
            print(f"[{run}] {self.num_timesteps} steps: solved {solved:.0%}", flush=True)
            return solved < 1.0

    callbacks: list[BaseCallback] = [Eval()]
    if a.mode.startswith("shaped"):
        callbacks.insert(0, ShapingDiagnostics(a.out / f"{run}_diagnostics.csv"))
    model.learn(total_timesteps=a.steps - model.num_timesteps, callback=CallbackList(callbacks), tb_log_name=run,
                reset_num_timesteps=not rows)
    env.close()
    eval_env.close()
    return rows


def read_settings(path: Path) -> dict[str, Any]:
    """A run's settings file as flag defaults (the recorded CPU left out). Runs committed before settings recorded
    ``steps`` take the step cap of the grid file beside them (``grid.json``: ``ppo.steps``), which fixed it."""
    saved = {k: v for k, v in json.loads(path.read_text()).items() if k not in RECORDED}
    grid = path.parent / "grid.json"
    if "steps" not in saved and grid.is_file():
        saved["steps"] = json.loads(grid.read_text())["ppo"]["steps"]
    return saved


def parse(argv: list[str] | None = None) -> Args:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--settings", type=Path, default=None,
                   help="a run's settings file (<run>.json): its values are the defaults of every flag below")
    for name, default in asdict(Args()).items():
        kind = type(default) if default is not None else str
        if kind is bool:
            p.add_argument(f"--{name.replace('_', '-')}", type=lambda s: s.lower() in ("1", "true", "yes"),
                           default=default, help="true|false")
        else:
            p.add_argument(f"--{name.replace('_', '-')}", type=kind, default=default)
    ns = p.parse_args(argv)
    if ns.settings is not None:
        saved = read_settings(ns.settings)
        unknown = sorted(set(saved) - set(asdict(Args())))
        if unknown:
            p.error(f"{ns.settings}: unknown settings {unknown}")
        p.set_defaults(**{k: shipped_or_path(v) if k == "weights" else v for k, v in saved.items()})
        ns = p.parse_args(argv)  # flags given beside --settings still win
    return Args(**{k: v for k, v in vars(ns).items() if k != "settings"} | {"out": Path(ns.out)})


if __name__ == "__main__":
    rows = train(parse())
    first = next((r["steps"] for r in rows if r["solved_fraction"] >= 1.0), None)
    final = f"{rows[-1]['solved_fraction']:.0%}" if rows else "-"
    print(f"first solved (all eval rollouts) at: {first or 'not solved'}; final {final}")

"""``rdino quickstart``: the whole pipeline at small scale, collect -> embed -> train -> evaluate.

Every stage resumes or skips when already complete, so re-running continues where a previous run stopped.
Pretrained DINOv3 weights are used when they can be had (``--weights FILE|hub``, ``$RDINO_DINOV3_WEIGHTS``, or
the hub when reachable); otherwise the seeded surrogate encoder, which the run announces at start and which
the model config and report record.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from rewarding_dino_gym.collect.collector import CollectConfig, collect
from rewarding_dino_gym.collect.dataset import summary_text
from rewarding_dino_gym.evaluation.evaluate import EvalConfig, evaluate
from rewarding_dino_gym.features.embed import EmbedConfig, embed
from rewarding_dino_gym.model.encoders import choose_encoder_weights
from rewarding_dino_gym.model.precision import Precision
from rewarding_dino_gym.registration import default_prompt
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.training.loop import TrainConfig, preset, train
from rewarding_dino_gym.training.presets import PRESETS, Preset

HELD_OUT_EVAL_TASKS = ("drawer-close-v3",)


class Stages:
    """Announces each stage with the elapsed time and records its wall time (quickstart.json)."""

    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.current: str | None = None
        self.minutes: dict[str, float] = {}

    def __call__(self, key: str, text: str) -> None:
        now = time.perf_counter()
        if self.current:
            self.minutes[self.current] = round((now - self.last) / 60, 2)
        self.current, self.last = key, now
        print(f"\n=== [{now - self.t0:6.0f} s] {text}", flush=True)


#: The dry run's encoder: one block of the preset's ViT-S/16 (same patch size, width, resolution, token count).
#: The full 12 blocks at 512 px cost minutes per hundred images on a CPU without native bf16 (the paper dry run
#: alone took >15 min there); the whole architecture is run once by the encoder tests instead.
DRY_RUN_ENCODER_KWARGS = {"depth": 1}


def dry_run_preset(p: Any) -> Any:
    """The preset's resolution, cameras and recipe, with tiny counts and a 1-block encoder (unless the preset sets
    its own encoder arguments): checks the whole path in about a minute on any CPU.

    At 512 px the head's first Linear is 8192 x 4096 (33.5M weights), so even one batch costs seconds on 2 cores:
    the dry run trains 2 batches of 64 pairs and validates on 128.
    """

    return Preset(**{**asdict(p), "tasks": p.tasks[:2], "epochs": 1, "pairs_per_epoch": 128, "batch_size": 64,
                     "random_episodes": 2, "expert_episodes": 2, "max_steps": 6, "eval_episodes": 1,
                     "encoder_kwargs": dict(p.encoder_kwargs) or dict(DRY_RUN_ENCODER_KWARGS),
                     "note": "dry run of " + p.note})


@dataclass
class QuickstartConfig:
    """What ``rdino quickstart`` runs (the arguments of :func:`run_quickstart`).

    Attributes:
        out: run directory: data/, run/, report/ and quickstart.json.
        preset: the scale (presets.PRESETS); cpu-quick (64 px) takes 7-11 min on 2 CPU cores (6.6 with native bf16,
            10.2 on an AVX2-only CPU).
        weights: DINOv3 weights: hub, hf-hub:OWNER/NAME, FILE or DIR (default: $RDINO_DINOV3_WEIGHTS, else hub when
            reachable, else the seeded surrogate).
        workers: collection worker processes.
        epochs: override the preset's epochs.
        dry_run: the preset's settings with tiny counts (about a minute).
        precision: every stage's: auto (bf16 autocast where the device runs it natively) | bf16 | fp32.
    """

    out: Path = Path("quickstart")
    preset: str = field(default="cpu-quick", metadata={"choices": sorted(PRESETS)})
    weights: str | None = None
    workers: int = 2
    epochs: int | None = None
    dry_run: bool = False
    precision: Precision = "auto"


def run_quickstart(out: Path = QuickstartConfig.out, preset_name: str = QuickstartConfig.preset,
                   weights: str | None = QuickstartConfig.weights, workers: int = QuickstartConfig.workers,
                   epochs: int | None = QuickstartConfig.epochs, dry_run: bool = QuickstartConfig.dry_run,
                   custom: Any = None, precision: Precision = QuickstartConfig.precision) -> Path:
    """Collect, embed, train and evaluate at the preset's scale; returns the best model's directory.

    ``custom``: a :class:`~rewarding_dino_gym.training.presets.Preset` to run instead of the named one
    (benchmarks compare
    resolutions this way); ``preset_name`` then only labels the run. ``precision``: every stage's
    (:mod:`.precision`; ``auto``: bf16 autocast where the device runs it natively, fp32 elsewhere).
    """

    p = custom if custom is not None else preset(preset_name)
    p = dry_run_preset(p) if dry_run else p
    stage = Stages()
    if dry_run:
        print(f"DRY RUN of preset {preset_name!r}: {p.image_size} px, tasks {list(p.tasks)}, tiny counts", flush=True)
    enc_weights = choose_encoder_weights(weights)
    if enc_weights == "random":
        print("NOTE: pretrained DINOv3 weights are not available here (no --weights, no $RDINO_DINOV3_WEIGHTS, hub "
              "unreachable): using the SEEDED SURROGATE encoder (random-init ViT-S/16). The pipeline runs the same; "
              "its numbers check the pipeline, not DINO features.", flush=True)
    else:
        print(f"encoder weights: {enc_weights}", flush=True)
    spec = RenderSpec(cameras=p.cameras, width=p.image_size, height=p.image_size, jitter_pos=0.01, jitter_rot_deg=3.0,
                      mesh_keep=p.mesh_keep)
    stage("collect", f"collect training set: {', '.join(p.tasks)}")
    train_ds = out / "data" / "train"
    collect(CollectConfig(out=train_ds, tasks=list(p.tasks), random_episodes=p.random_episodes,
                          expert_episodes=p.expert_episodes, max_steps=p.max_steps, render=spec, seed=0,
                          workers=workers))
    print(summary_text(train_ds))
    stage("collect_eval", "collect evaluation set (seed 1, plus held-out drawer-close)")
    eval_ds = out / "data" / "eval"
    collect(CollectConfig(out=eval_ds, tasks=[*p.tasks, *HELD_OUT_EVAL_TASKS], random_episodes=p.eval_episodes,
                          expert_episodes=p.eval_episodes, max_steps=p.max_steps, render=spec, seed=1,
                          workers=workers))
    stage("embed", "embed training set (frames kept by dedup)")
    if p.encoder_kwargs:
        print(f"encoder build arguments {p.encoder_kwargs} (recorded in the cache and the model config)", flush=True)
    cache = embed(EmbedConfig(dataset=train_ds, encoder_weights=enc_weights, kept_only=True,
                              encoder_kwargs=dict(p.encoder_kwargs), precision=precision))
    stage("train", f"train ({preset_name})")
    run_dir = out / "run"
    result = train(TrainConfig(features=cache.root, out=run_dir, epochs=epochs or p.epochs,
                               pairs_per_epoch=p.pairs_per_epoch, batch_size=p.batch_size, lr=p.lr,
                               val_pairs=128 if dry_run else 4096, lr_schedule=p.lr_schedule, preset=preset_name,
                               tasks=tuple(p.tasks), precision=precision))
    stage("evaluate", "evaluate on the evaluation set (embeds it first)")
    model_dir = run_dir / "best"
    report = evaluate(EvalConfig(model=model_dir, dataset=eval_ds, out=out / "report",
                                 best_config=preset_name == "paper", pairs_per_task=2000 if dry_run else 20_000,
                                 save_calibration=True, precision=precision))
    stage("done", "done")
    summary = _summary(stage, enc_weights, model_dir, out / "report", result, report)
    (out / "quickstart.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(usage_text(model_dir, p.tasks[0], summary))
    return model_dir


def _summary(stage: Stages, enc_weights: str, model_dir: Path, report_dir: Path, result: Any,
             report: dict[str, Any]) -> dict[str, Any]:
    """What quickstart.json records: wall time per stage, the encoder, and the headline numbers."""
    overall = report["overall"]
    return {"seconds": round(time.perf_counter() - stage.t0, 1), "minutes_per_stage": stage.minutes,
            "encoder_weights": enc_weights, "surrogate": enc_weights == "random", "model": str(model_dir),
            "report": str(report_dir), "best_val_accuracy": result.best_val_accuracy,
            "eval_accuracy": overall["accuracy"], "eval_baselines": overall["baselines"],
            "eval_tau_random": overall["tau_mean"]["random"], "eval_tau_expert": overall["tau_mean"]["expert"],
            "beats_baselines": (report.get("verdict") or {}).get("beats_baselines")}


def usage_text(model_dir: Path, task: str, summary: dict) -> str:
    tag = " (SURROGATE encoder)" if summary["surrogate"] else ""
    val = summary["best_val_accuracy"]
    val_text = "-" if val is None else f"{val:.3f}"
    beats = {True: "beats every trivial baseline", False: "does NOT beat every trivial baseline (see the report)",
             None: "no verdict"}[summary.get("beats_baselines")]
    b = summary["eval_baselines"]

    prompt = default_prompt(task)
    return f"""
Model: {model_dir}{tag}
  {beats}: evaluation set accuracy {summary['eval_accuracy']:.3f} (baselines: policy kind \
{b['policy_kind']:.3f}, step index {b['step_index']:.3f}, both {b['policy_then_step']:.3f}); Kendall tau random \
{summary['eval_tau_random']:.3f}, expert {summary['eval_tau_expert']:.3f}; validation {val_text}
  report: {summary['report']}/report.md; minutes per stage: {summary.get('minutes_per_stage')}

Use it:
  # wrap any Meta-World env
  from rewarding_dino_gym import RewardModel, PBRSRewardWrapper
  env = PBRSRewardWrapper(base_env, RewardModel.from_pretrained("{model_dir}"), prompt="{prompt}")
  # or make a registered shaped env
  import gymnasium as gym, rewarding_dino_gym
  env = gym.make("RewardingDINO/{task}", weights="{model_dir}")
  # train SB3 PPO on it
  python examples/sb3_ppo.py --task {task} --weights {model_dir}
  # score recorded frames offline
  rdino score {model_dir} frames_gripper/ frames_corner/ --prompt "{prompt}"
"""

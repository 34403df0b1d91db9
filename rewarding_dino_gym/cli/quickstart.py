"""``rdino quickstart``: the whole pipeline at small scale, collect -> embed -> train -> evaluate.

Every stage resumes or skips when already complete, so re-running continues where a previous run stopped.
The image encoder is the preset's (``--encoder NAME`` picks another: a DINOv2 model for instance, at a preset
whose image size is a multiple of its patch size). Its pretrained weights are used when they can be had
(``--encoder-weights FILE|hub``, its family's ``$RDINO_<FAMILY>_WEIGHTS``, or the hub when reachable); otherwise the
seeded surrogate encoder, which the run announces at start and which the model config and report record.

:func:`run_quickstart` is the library function (benchmarks call it with a custom preset); :func:`add_arguments`
and :func:`run` are the subcommand, its flags generated from :class:`QuickstartConfig`.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from rewarding_dino_gym._deprecated import renamed_kwarg
from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.collect.collector import CollectConfig, collect
from rewarding_dino_gym.collect.dataset import summary_text
from rewarding_dino_gym.evaluation.evaluate import EvalConfig, evaluate
from rewarding_dino_gym.features.embed import EmbedConfig, embed
from rewarding_dino_gym.model.encoders import EncoderSpec, choose_encoder_weights
from rewarding_dino_gym.model.families import family_of
from rewarding_dino_gym.model.precision import Precision
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.tasks.catalogue import default_prompt
from rewarding_dino_gym.training.loop import TrainConfig, preset, train
from rewarding_dino_gym.training.presets import PRESETS, Preset

HELD_OUT_EVAL_TASKS = ("drawer-close-v3",)


class Stages:
    """Announces each stage with the elapsed time and records its wall time (quickstart.json).

    Attributes:
        t0: when the run started (``time.perf_counter()``).
        current: the stage running; None before the first.
        minutes: stage -> its wall time in minutes, for the stages that ended.

    Example:
        >>> stage = Stages()
        >>> stage("collect", "collect training set")  # doctest: +ELLIPSIS
        <BLANKLINE>
        === [     0 s] collect training set
        >>> stage("done", "done")  # doctest: +ELLIPSIS
        <BLANKLINE>
        === [...] done
        >>> list(stage.minutes)
        ['collect']
    """

    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.current: str | None = None
        self.minutes: dict[str, float] = {}

    def __call__(self, key: str, text: str) -> None:
        """Start a stage: the previous one's wall time is recorded, and the new one announced.

        Args:
            key: the stage's key in ``minutes``.
            text: what the announcement says.
        """
        now = time.perf_counter()
        if self.current:
            self.minutes[self.current] = round((now - self.last) / 60, 2)
        self.current, self.last = key, now
        print(f"\n=== [{now - self.t0:6.0f} s] {text}", flush=True)


#: The dry run's encoder: one block of the preset's ViT (same patch size, width, resolution, token count).
#: The full 12 blocks at 512 px cost minutes per hundred images on a CPU without native bf16 (the paper dry run
#: alone took >15 min there); the whole architecture is run once by the encoder tests instead.
DRY_RUN_ENCODER_KWARGS = {"depth": 1}


def dry_run_preset(p: Preset) -> Preset:
    """The preset's resolution, cameras and recipe, with tiny counts and a 1-block encoder (unless the preset sets
    its own encoder arguments): checks the whole path in about a minute on any CPU.

    At 512 px the head's first Linear is 8192 x 4096 (33.5M weights), so even one batch costs seconds on 2 cores:
    the dry run trains 2 batches of 64 pairs and validates on 128.

    Args:
        p: the preset.

    Returns:
        The dry run's preset: its first 2 tasks, 1 epoch of 128 pairs in batches of 64, 2 + 2 episodes of 6 steps
        per task, 1 + 1 evaluation episodes.

    Example:
        >>> d = dry_run_preset(preset("paper"))
        >>> d.image_size, len(d.tasks), d.encoder_kwargs, d.epochs
        (512, 2, {'depth': 1}, 1)
    """

    return Preset(**{**asdict(p), "tasks": p.tasks[:2], "epochs": 1, "pairs_per_epoch": 128, "batch_size": 64,
                     "random_episodes": 2, "expert_episodes": 2, "max_steps": 6, "eval_episodes": 1,
                     "encoder_kwargs": dict(p.encoder_kwargs) or dict(DRY_RUN_ENCODER_KWARGS),
                     "note": "dry run of " + p.note})


def with_encoder(p: Preset, encoder: str | None) -> Preset:
    """A preset with another image encoder, refused up front where its image size does not fit the encoder's
    patches.

    Args:
        p: the preset.
        encoder: the encoder's timm model name; None: the preset's own.

    Returns:
        The preset (a copy with ``encoder`` when one is given).

    Raises:
        ValueError: the preset's image size is no multiple of the encoder's patch size (the message names valid
            sizes and the presets made for that family).

    Example:
        >>> with_encoder(preset("cpu-quick"), "vit_small_patch14_dinov2.lvd142m")
        Traceback (most recent call last):
        ...
        ValueError: image_size=64 is not a multiple of the patch size 14 ... (cpu-quick-dinov2, paper-dinov2)
    """
    p = p if encoder is None else Preset(**{**asdict(p), "encoder": encoder})
    try:
        EncoderSpec(name=p.encoder_name, image_size=p.image_size)
    except ValueError as e:
        family = family_of(p.encoder_name)
        fits = sorted(n for n, q in PRESETS.items() if family_of(q.encoder_name) is family)
        raise ValueError(f"{e}. The preset renders at {p.image_size} px: choose a preset for {family.title} "
                         f"({', '.join(fits) or 'none yet'})") from None
    return p


def announce_encoder(name: str, encoder_weights: str | None) -> str:
    """The encoder's weights by the one rule (:func:`~.encoders.choose_encoder_weights`), said at the start (a
    NOTE when it is the seeded surrogate).

    Args:
        name: the encoder's timm model name.
        encoder_weights: the weights asked for; None: the rule decides.

    Returns:
        The weights source.

    Example:
        >>> announce_encoder("vit_small_patch16_dinov3.lvd1689m", "hub")
        encoder vit_small_patch16_dinov3.lvd1689m (DINOv3), weights: hub
        'hub'
    """
    family = family_of(name)
    weights = choose_encoder_weights(encoder_weights, name)
    if weights == "random":
        print(f"NOTE: pretrained {family.title} weights are not available here (no --encoder-weights, no "
              f"${family.weights_env_var}, hub unreachable): using the SEEDED SURROGATE encoder (random-init "
              f"{name}). The pipeline runs the same; its numbers check the pipeline, not DINO features.", flush=True)
    else:
        print(f"encoder {name} ({family.title}), weights: {weights}", flush=True)
    return weights


@dataclass
class QuickstartConfig:
    """What ``rdino quickstart`` runs (the arguments of :func:`run_quickstart`).

    Attributes:
        out: run directory: data/, run/, report/ and quickstart.json.
        preset: the scale (presets.PRESETS); cpu-quick (64 px) takes 7-11 min on 2 CPU cores (6.6 with native bf16,
            10.2 on an AVX2-only CPU).
        encoder: the image encoder's timm model name (default: the preset's), e.g. vit_small_patch14_dinov2.lvd142m
            with --preset cpu-quick-dinov2; the preset's image size must be a multiple of its patch size.
        encoder_weights: the image encoder's weights: hub, hf-hub:OWNER/NAME, torch-hub, FILE or DIR (default:
            its family's $RDINO_<FAMILY>_WEIGHTS, else the hub when reachable, else the seeded surrogate).
        workers: collection worker processes.
        epochs: override the preset's epochs.
        dry_run: the preset's settings with tiny counts (about a minute).
        precision: every stage's: auto (model.precision's rule: int8 for the surrogate encoder on
            a CPU with the fast extra and no AMX, else bf16 where native, else fp32) | bf16 | fp32 | int8.

    Example:
        >>> import argparse
        >>> p = argparse.ArgumentParser()
        >>> add_arguments(p)
        >>> c = config_from_args(QuickstartConfig, p.parse_args(["--dry-run", "--preset", "cpu-quick-dinov2"]))
        >>> c.out.as_posix(), c.preset, c.dry_run, c.encoder_weights
        ('quickstart', 'cpu-quick-dinov2', True, None)
    """

    out: Path = Path("quickstart")
    preset: str = field(default="cpu-quick", metadata={"choices": sorted(PRESETS)})
    encoder: str | None = None
    encoder_weights: str | None = field(default=None, metadata={"deprecated_flags": ("--weights",)})
    workers: int = 2
    epochs: int | None = None
    dry_run: bool = False
    precision: Precision = "auto"


def run_quickstart(out: Path = QuickstartConfig.out, preset_name: str = QuickstartConfig.preset,
                   encoder_weights: str | None = QuickstartConfig.encoder_weights,
                   workers: int = QuickstartConfig.workers, epochs: int | None = QuickstartConfig.epochs,
                   dry_run: bool = QuickstartConfig.dry_run, custom: Preset | None = None,
                   precision: Precision = QuickstartConfig.precision, encoder: str | None = QuickstartConfig.encoder,
                   **deprecated: Any) -> Path:
    """Collect, embed, train and evaluate at the preset's scale.

    Every stage resumes or skips when already complete; the run prints each stage and, at the end, how to use the
    model, and writes ``out/quickstart.json`` (wall time per stage, the encoder, the headline numbers).

    Args:
        out: the run directory: ``data/``, ``run/``, ``report/`` and ``quickstart.json``.
        preset_name: the preset (:data:`~rewarding_dino_gym.training.presets.PRESETS`); with ``custom``, only the
            run's label.
        encoder_weights: the image encoder's weights (``hub``, ``hf-hub:OWNER/NAME``, ``torch-hub``, a file or
            directory); None: its family's ``$RDINO_<FAMILY>_WEIGHTS``, else the hub when reachable, else the
            seeded surrogate.
        workers: collection worker processes.
        epochs: overrides the preset's epochs.
        dry_run: the preset's settings with tiny counts (:func:`dry_run_preset`).
        custom: a :class:`~rewarding_dino_gym.training.presets.Preset` to run instead of the named one (benchmarks
            compare resolutions this way).
        precision: every stage's (``auto``: :mod:`~rewarding_dino_gym.model.precision`'s rule, ``bf16``, ``fp32``,
            ``int8``).
        encoder: the image encoder's timm model name; None: the preset's.
        **deprecated: ``weights=``, 0.2's name of ``encoder_weights``.

    Returns:
        The best model's directory (``out/run/best``).

    Raises:
        TypeError: an unexpected keyword argument, or both ``weights=`` and ``encoder_weights=``.
        ValueError: an unknown preset, or one whose image size does not fit the encoder's patches.

    Warns:
        DeprecationWarning: ``weights=`` was passed.
    """
    extra = renamed_kwarg("rewarding_dino_gym.cli.quickstart.run_quickstart",
                          {"encoder_weights": encoder_weights, **deprecated}, "weights", "encoder_weights")
    encoder_weights = extra.pop("encoder_weights")
    if extra:
        raise TypeError(f"run_quickstart() got unexpected keyword arguments {sorted(extra)}")
    p = with_encoder(custom if custom is not None else preset(preset_name), encoder)
    p = dry_run_preset(p) if dry_run else p
    stage = Stages()
    if dry_run:
        print(f"DRY RUN of preset {preset_name!r}: {p.image_size} px, tasks {list(p.tasks)}, tiny counts", flush=True)
    enc_weights = announce_encoder(p.encoder_name, encoder_weights)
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
    cache = embed(EmbedConfig(dataset=train_ds, encoder_name=p.encoder_name, encoder_weights=enc_weights,
                              kept_only=True, encoder_kwargs=dict(p.encoder_kwargs), precision=precision))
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
    summary = {**_summary(stage, enc_weights, model_dir, out / "report", result, report),
               "encoder": cache.encoder_spec.name, "encoder_family": cache.encoder_spec.family}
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


def usage_text(model_dir: Path, task: str, summary: dict[str, Any]) -> str:
    """What the run prints at the end: the model, its headline numbers, and how to use it.

    Args:
        model_dir: the best model's directory.
        task: the task the usage lines name.
        summary: what ``quickstart.json`` records (surrogate, accuracies, baselines, taus, verdict).

    Returns:
        The text.
    """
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
  env = gym.make("RewardingDINO/{task}", head="{model_dir}")
  # train SB3 PPO on it
  python examples/sb3_ppo.py --task {task} --head {model_dir}
  # score recorded frames offline
  rdino score {model_dir} frames_gripper/ frames_corner/ --prompt "{prompt}"
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino quickstart``'s arguments: one per :class:`QuickstartConfig` field.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, QuickstartConfig)


def run(args: argparse.Namespace) -> int:
    """Run ``rdino quickstart`` (:func:`run_quickstart`).

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    c = config_from_args(QuickstartConfig, args)
    run_quickstart(c.out, c.preset, c.encoder_weights, c.workers, c.epochs, c.dry_run, precision=c.precision,
                   encoder=c.encoder)
    return 0

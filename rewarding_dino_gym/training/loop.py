"""``rdino train``: RankNet training of the reward head on a feature cache (the encoder never runs here).

Recipe (paper, "Model Training"): AdamW (default betas, decoupled weight decay 0.03), lr 3e-4, loss temperature
2, batch 512 pairs, an epoch = 100,000 pairs, 3000 epochs. Every epoch draws its pairs from an RNG seeded by
(seed, epoch), so resuming from the last epoch's checkpoint (head, optimiser, history) continues exactly the
sequence an uninterrupted run would have produced.

Outputs in ``out``: ``best/`` and ``last/`` (``save_pretrained`` model directories), ``trainer_state.pt``
(optimiser + history, loaded with ``weights_only=True``), ``metrics.csv``, TensorBoard events in ``tb/``, and
``train_config.json``.
"""

from __future__ import annotations

import json
import logging
import time
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from rewarding_dino_gym.collect.dataset import Dataset, run_relative
from rewarding_dino_gym.features.compress import TrainingHead, cache_projection
from rewarding_dino_gym.features.embed import FeatureCache
from rewarding_dino_gym.model.encoders import SurrogateEncoderWarning, resolve_device
from rewarding_dino_gym.model.head import HeadConfig, RewardHead
from rewarding_dino_gym.model.precision import cache_precision
from rewarding_dino_gym.model.provenance import Recipe, TrainingRecord
from rewarding_dino_gym.model.reward_model import RewardModel, RewardModelConfig
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.tasks.catalogue import held_out_tasks, is_builtin
from rewarding_dino_gym.training import ddp
from rewarding_dino_gym.training.batches import TokenBatcher, compute_dtype, prefetch
from rewarding_dino_gym.training.checkpoint import resolved_recipe, restore, resume_keys, save_checkpoint  # noqa: F401  (resume_keys re-exported)
from rewarding_dino_gym.training.ddp import barrier, mean_across_ranks, partition_rngs
from rewarding_dino_gym.training.losses import pairwise_logistic_loss
from rewarding_dino_gym.training.pairs import (
    AnalyticRewardSource,
    DemoOrderSource,
    PairBatch,
    PairSampler,
    PairSource,
    PreferenceFileSource,
    SparseSuccessSource,
    concat_batches,
    split_trajectories,
    task_prompts,
)
from rewarding_dino_gym.training.presets import PRESETS, Preset, check_preset_encoder, preset  # noqa: F401  (re-exported: train.preset is the public name)
from rewarding_dino_gym.training.train_config import (  # noqa: F401  (re-exported: loop was their home)
    DEFAULT_PRESET,
    PRESET_RECIPE,
    LrSchedule,
    Supervision,
    TokenStorage,
    TrainConfig,
)

log = logging.getLogger(__name__)


def make_source(config: TrainConfig, index: dict[str, np.ndarray]) -> PairSource:
    """The pair source of a run's supervision.

    Args:
        config: the run's config (``supervision``, and ``min_delta``/``policy_share`` or ``preference_file``).
        index: the dataset's per-frame index (:attr:`~rewarding_dino_gym.collect.dataset.Dataset.index`).

    Returns:
        ``analytic``: :class:`~.pairs.AnalyticRewardSource`; ``sparse``: :class:`~.pairs.SparseSuccessSource`;
        ``demo``: :class:`~.pairs.DemoOrderSource`; ``preferences``: :class:`~.pairs.PreferenceFileSource`.
    """
    kind = config.supervision
    if kind == "analytic":
        return AnalyticRewardSource(index["reward_norm"], config.min_delta, index["policy"], config.policy_share)
    if kind == "sparse":
        return SparseSuccessSource(index["success"].astype(bool))
    if kind == "demo":
        return DemoOrderSource(index["traj"], index["step"], index["policy"], index["success"].astype(bool))
    return PreferenceFileSource(config.preference_file, index["shard"], index["frame"])


# ------------------------------------------------------------------------------------------------- setup
@dataclass
class Setup:
    """Everything a training run holds between steps (built by :func:`setup`).

    Attributes:
        model: the reward model whose head trains (its config collects the training record).
        sampler: draws the training pairs of every task.
        val_batch: the fixed validation pairs (held-out trajectories, analytic rewards); None: no task has any.
        batcher: gathers a batch's tokens from the feature cache, in the head's dtype.
        goals: ``(P, G)`` goal embeddings, one row per (task, prompt).
        prompts: ``(task, prompt)`` per goal row.
        device: where the head and the batches are.
        dtype: the head's autocast dtype (``torch.bfloat16`` or ``torch.float32``).
        val_batcher: float16 tokens from the memmap, in float32: validation scores as deployed.
        group_samplers: one sampler per task partition (the sampler itself when there is one).
        dist: the rank under torchrun; None: a single process.
        forward: the head, or the head in ``DistributedDataParallel`` (what training calls).
        trained: ``model.head`` (k-dim on a compressed cache), its projection and its folded form.
    """

    model: RewardModel
    sampler: PairSampler
    val_batch: PairBatch | None
    batcher: TokenBatcher
    goals: torch.Tensor  # (P, G) goal embeddings, one row per (task, prompt)
    prompts: list[tuple[str, str]]  # (task, prompt) per goal row
    device: torch.device
    dtype: torch.dtype  # the head's autocast dtype (torch.bfloat16 or torch.float32)
    val_batcher: TokenBatcher  # float16 tokens from the memmap: validation scores as deployed, in float32
    group_samplers: list[PairSampler] = field(default_factory=list)  # one per task partition
    dist: ddp.DistInfo | None = None
    forward: torch.nn.Module | None = None  # the head, or the head in DistributedDataParallel (what training calls)
    trained: TrainingHead | None = None  # model.head (k-dim on a compressed cache), its projection, its folded form


def _build_model(config: TrainConfig, cache: Any, grip: str, second_views: list[str], device: Any) -> Any:
    spec = cache.encoder_spec  # the cache's whole encoder record, its own seed included
    check_preset_encoder(config.preset, spec, config.features, default=DEFAULT_PRESET)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SurrogateEncoderWarning)  # the cache already says surrogate; logged below
        enc = spec.build("cpu")  # refuses weights whose fingerprint is not the cache's
    render = RenderSpec(**cache.meta["render"]).with_cameras([grip, second_views[0]])
    mcfg = RewardModelConfig(encoder=spec, num_views=2, seed=config.seed, render=render,
                             head=HeadConfig(film_hidden=config.film_hidden))
    model = RewardModel.from_config(mcfg, image_encoder=enc)
    if cache.meta.get("compression"):
        # trained on k-dim PCA tokens; model.config.head stays the full-token head the checkpoints fold into

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            model.head = RewardHead(HeadConfig(**{**model.config.head.to_dict(), "token_dim": cache.meta["dim"]}))
    model.head.to(device)
    return model


def training_task_list(asked: tuple[str, ...] | None, dataset_tasks: list[str],
                       held_out: set[str] | None = None) -> list[str]:
    """The tasks to train on: those asked for by name, else the dataset's less the held-out ones.

    A held-out task (drawer-close-v3) is trained on only when named (with a log warning): a ``--tasks paper``
    dataset holds it for evaluation, and training on it would leave the report without a held-out section.

    Args:
        asked: the tasks named (``TrainConfig.tasks``); None or empty: the dataset's.
        dataset_tasks: the dataset's tasks.
        held_out: the held-out tasks; None: the catalogue's.

    Returns:
        The task names.

    Raises:
        ValueError: nothing is asked for and the dataset holds only held-out tasks.

    Example:
        >>> training_task_list(None, ["drawer-open-v3", "drawer-close-v3"])
        ['drawer-open-v3']
    """
    held_out = set(held_out_tasks()) if held_out is None else held_out
    if asked:
        named = [t for t in asked if t in held_out]
        if named:
            log.warning("training on held-out task(s) %s because they were named in tasks", named)
        return list(asked)
    tasks = [t for t in dataset_tasks if t not in held_out]
    if not tasks:
        raise ValueError(f"the dataset holds only held-out tasks {dataset_tasks}; name them in --tasks to train on "
                         "them anyway")
    return tasks


def setup(config: TrainConfig, dist: ddp.DistInfo | None = None) -> Setup:
    """Everything training needs, with every bad config a clear error before the first step.

    Args:
        config: the run's config.
        dist: the rank's :class:`~rewarding_dino_gym.training.ddp.DistInfo` under torchrun; None: a single process.

    Returns:
        The run's state: model, samplers, validation pairs, batchers, goal embeddings.

    Raises:
        ValueError: the dataset changed since it was embedded, or a task asked for is not in the dataset (a camera
            the cache lacks, a dataset of held-out tasks only and a preset made for another encoder than the
            cache's are ``ValueError`` too, from the checks this calls).
    """

    cache = FeatureCache(config.features)
    ds = Dataset(cache.meta["dataset"])
    if ds.num_frames != cache.meta["dataset_frames"]:
        raise ValueError(f"dataset {ds.root} changed since it was embedded ({ds.num_frames} vs "
                         f"{cache.meta['dataset_frames']} frames); re-run rdino embed")
    grip = config.gripper_camera or RenderSpec(**cache.meta["render"]).gripper_camera
    cache.check_camera(grip)
    second = list(config.second_views or [c for c in cache.cameras if c != grip])
    for c in second:
        cache.check_camera(c)
    tasks = training_task_list(config.tasks, ds.tasks, {t for t in ds.tasks if ds.task_spec(t).split == "held_out"})
    missing = [t for t in tasks if t not in ds.tasks]
    if missing:
        raise ValueError(f"task(s) {missing} are not in the dataset; it has {ds.tasks}")
    sampler, groups, val_batch, prompts, n_val = _samplers(config, ds, cache, tasks, second)
    dist = dist or ddp.DistInfo()
    device = ddp.device_for(dist, resolve_device(config.device))
    model = _build_model(config, cache, grip, second, device)
    # through the model, so the head records the text encoder's fingerprint
    goals = torch.from_numpy(model.text_encoder.embed([p for _, p in prompts])).to(device)
    model.config.training, notes = _provenance(config, ds, cache, tasks, second, n_val)
    model.config.metadata.update(notes)

    dtype = compute_dtype(config.precision, device)
    # a rank reads only its own tasks' rows: memory-mapped, not the whole cache resident on every rank
    storage = "memmap" if dist.enabled and config.token_storage == "auto" else config.token_storage
    batcher = TokenBatcher(cache, grip, second, device, dtype, storage)
    val_batcher = TokenBatcher(cache, grip, second, device, torch.float32, "memmap", ring=1)

    projection = cache_projection(cache)
    if projection is not None:
        model.config.metadata["compression"] = {k: cache.meta["compression"][k]
                                                for k in ("method", "k", "full_dim", "slots", "explained_variance")}
    ddp.init_process_group(dist, device)
    return Setup(model, sampler, val_batch, batcher, goals, prompts, device, dtype, val_batcher, groups, dist,
                 ddp.wrap(model.head, dist, device), TrainingHead(model.head, projection))


def _samplers(config: TrainConfig, ds: Dataset, cache: FeatureCache, tasks: list[str], second: list[str]
              ) -> tuple[PairSampler, list[PairSampler], PairBatch | None, list[tuple[int, str]], int]:
    """The training sampler (and its per-rank task groups), the fixed validation batch (held-out trajectories,
    analytic pairs), the prompt list, and how many frames validation holds."""
    ix = ds.index
    in_cache = np.zeros(ds.num_frames, bool)
    in_cache[cache.rows] = True
    val = split_trajectories(ix["traj"], ix["task"], ix["policy"], config.val_fraction, config.seed)
    prompts, per_task_prompts = task_prompts([ds.task_spec(t) for t in tasks])
    rows = {ti: np.flatnonzero(in_cache & ~val & (ix["task"] == ds.tasks.index(t))) for ti, t in enumerate(tasks)}
    task_of_row = np.full(ds.num_frames, -1)
    for ti, t in enumerate(tasks):
        task_of_row[ix["task"] == ds.tasks.index(t)] = ti
    source = make_source(config, ix)
    sampler = PairSampler(source, task_of_row, rows, per_task_prompts, second)
    groups = [sampler] if config.task_partitions == 1 else [
        PairSampler(source, task_of_row, {t: rows[t] for t in g}, per_task_prompts, second)
        for g in ddp.task_groups(sorted(rows), config.task_partitions)]
    val_source = AnalyticRewardSource(ix["reward_norm"], config.min_delta)
    val_rows = {ti: r for ti, t in enumerate(tasks)
                if val_source.has_pairs(r := np.flatnonzero(in_cache & val & (ix["task"] == ds.tasks.index(t))))}
    val_batch = (PairSampler(val_source, task_of_row, val_rows, per_task_prompts, second)
                 .sample(config.val_pairs, np.random.default_rng([config.seed, 99])) if val_rows else None)
    return sampler, groups, val_batch, prompts, int(val.sum())


def _provenance(config: TrainConfig, ds: Any, cache: Any, tasks: list[str], second: list[str],
                n_val: int) -> tuple[Any, dict[str, Any]]:
    """The typed training record later stages read, and free-form notes for people."""
    specs = {t: ds.task_spec(t) for t in tasks}
    record = TrainingRecord(
        tasks=list(tasks), prompts={t: list(specs[t].prompts) for t in tasks},
        held_out_prompts={t: list(specs[t].held_out_prompts) for t in tasks}, second_view_choices=list(second),
        recipe=Recipe(**{f.name: getattr(config, f.name) for f in fields(Recipe)}), supervision=config.supervision,
        task_specs={t: s for t, s in specs.items() if not is_builtin(t)})
    notes = {"dataset": run_relative(ds.root, config.out), "dataset_frames": ds.num_frames,
             "training_rows": int(len(cache.rows)) - n_val,
             "surrogate_encoder": bool(cache.encoder_spec.surrogate),
             # the tokens' precision (fp32, bf16, int8): the head binds to the fp32 encoder and runs under any
             "embedding_precision": cache_precision(cache.meta),
             **({"embedding_path": cache.meta["encoder_path"]} if cache.meta.get("encoder_path") else {})}
    return record, notes


# ------------------------------------------------------------------------------------------------- loop
def _scores(s: Setup, batch: PairBatch, tokens: Any, autocast: bool = True) -> Any:
    index = torch.from_numpy(np.concatenate([batch.prompt, batch.prompt])).to(s.device)
    head = s.forward if s.forward is not None and s.model.head.training else s.model.head
    with torch.autocast(s.device.type, dtype=torch.bfloat16, enabled=autocast and s.dtype == torch.bfloat16):
        out = head(tokens, s.goals, goal_index=index).float()  # FiLM once per (task, prompt), not per row
    return out[: len(batch.better)], out[len(batch.better) :]


def validate(s: Setup, batch_size: int = 512) -> float | None:
    """Pairwise accuracy on the fixed validation pairs (held-out trajectories, analytic rewards).

    Also stores the 5th/95th percentiles of the validation scores in the model's metadata: the shaping
    wrapper maps raw scores (arbitrary scale) to ~[0, 1] with them.

    Scored as deployed: float32, from the cache's float16 tokens. bfloat16 scores (training's autocast) flip
    pairs whose reward differs by 1-2% and cost ~0.05 validation accuracy, although training itself is unharmed.

    Args:
        s: the run's state.
        batch_size: pairs scored at a time.

    Returns:
        The share of pairs ranked right; None when the run has no validation pairs.
    """
    if s.val_batch is None:
        return None
    s.model.head.eval()
    vb, correct, scores = s.val_batch, 0, []
    with torch.inference_mode():
        for i in range(0, len(vb.better), batch_size):
            part = PairBatch(*(getattr(vb, f)[i : i + batch_size] for f in ("better", "worse", "task", "prompt",
                                                                               "second_view")))
            a, b = _scores(s, part, s.val_batcher.gather(part), autocast=False)
            correct += int((a > b).sum())
            scores += [a.cpu().numpy(), b.cpu().numpy()]
    s.model.config.training.score_percentiles = np.percentile(np.concatenate(scores), [5, 95]).tolist()
    return correct / len(vb.better)


def learning_rate(config: TrainConfig, step: int, total: int) -> float:
    """The learning rate at a global step: a pure function of the step, so resuming needs no scheduler state.

    Args:
        config: the run's config (``lr``, ``lr_schedule``).
        step: the global optimiser step (from 0).
        total: the run's steps.

    Returns:
        ``lr`` (constant), or the cosine from ``lr`` down to ``0.05 lr`` at ``total``.

    Example:
        >>> c = TrainConfig(features="f", out="o", lr=1e-3, lr_schedule="cosine")
        >>> learning_rate(c, 0, 100), round(learning_rate(c, 100, 100), 8)
        (0.001, 5e-05)
    """
    if config.lr_schedule == "constant":
        return config.lr
    return float(config.lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * min(step / max(total, 1), 1.0)))))


def train_epoch(s: Setup, config: TrainConfig, optimizer: torch.optim.Optimizer, epoch: int) -> list[float]:
    """One epoch of optimiser steps, its pairs drawn from RNGs seeded by ``(seed, epoch)`` (an exact resume at
    epoch boundaries).

    Args:
        s: the run's state.
        config: the run's config (recipe, task partitions).
        optimizer: the head's optimiser; its learning rate is set at every step (:func:`learning_rate`).
        epoch: the epoch number, from 1.

    Returns:
        The loss of every step.
    """
    rngs = partition_rngs(config.seed, epoch, config.task_partitions)  # per epoch: exact resume at epoch boundaries
    steps = config.pairs_per_epoch // config.batch_size
    mine = [s.dist.rank] if s.dist is not None and s.dist.enabled else range(config.task_partitions)
    per = config.batch_size // config.task_partitions
    batches = [concat_batches([s.group_samplers[p].sample(per, rngs[p]) for p in mine]) for _ in range(steps)]
    s.model.head.train()
    losses = []
    make = lambda i: (batches[i], s.batcher.gather(batches[i]))
    # a resident gather is one in-place index_select, cheaper than a thread competing for the cores; reading a
    # memmap is I/O and overlaps the step on a prefetch thread
    loader = (make(i) for i in range(steps)) if s.batcher.storage == "resident" else prefetch(make, steps)
    for k, (batch, tokens) in enumerate(tqdm(loader, total=steps, desc=f"epoch {epoch}", leave=False, unit="batch")):
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(config, (epoch - 1) * steps + k, config.epochs * steps)
        optimizer.zero_grad(set_to_none=True)
        losses.append(_backward(s, batch, tokens, len(mine), config.tau))
        optimizer.step()
    return losses


def _backward(s: Setup, batch: PairBatch, tokens: Any, parts: int, tau: float) -> float:
    """Gradients of the mean loss over ``parts`` equal sub-batches (one per task partition), accumulated one
    sub-batch at a time: the same operations, on the same rows, as ``parts`` DDP ranks, so one process reproduces
    a torchrun run (Adam turns float noise in near-zero gradients into full steps, so the order matters)."""
    n = len(batch.better)
    per = n // parts
    total = 0.0
    for p in range(parts):
        if parts == 1:
            sub, tok = batch, tokens
        else:
            rows = slice(p * per, (p + 1) * per)
            sub = PairBatch(*(getattr(batch, f)[rows] for f in PairBatch.__dataclass_fields__))
            tok = torch.cat([tokens[rows], tokens[n + p * per : n + (p + 1) * per]])
        a, b = _scores(s, sub, tok)
        loss = pairwise_logistic_loss(a - b, a.new_ones(len(a)), tau)
        (loss / parts if parts > 1 else loss).backward()  # a power-of-two 1/parts scales exactly, as DDP's mean
        total += float(loss.detach()) / parts
    return total


# ------------------------------------------------------------------------------------------------- driver
@dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        out: the run directory (``best/``, ``last/``, ``metrics.csv``, ...).
        best_val_accuracy: the best validation pairwise accuracy; None: the run had no validation pairs.
        history: one record per epoch: ``epoch``, ``train_loss``, ``val_accuracy``, ``pairs_per_s``, ``seconds``,
            ``losses``.
    """

    out: Path
    best_val_accuracy: float | None
    history: list[dict[str, Any]]


def train(config: TrainConfig, progress: bool = True) -> TrainResult:
    """Train (or resume) to ``config.epochs``.

    Under ``torchrun`` every rank runs this; see :mod:`rewarding_dino_gym.training.ddp`.

    Args:
        config: the run's config.
        progress: print a line per epoch (rank 0 only).

    Returns:
        The run directory, the best validation accuracy and the history.

    Raises:
        ValueError: ``task_partitions`` is neither 1 nor torchrun's world size (and :func:`setup`'s errors).
    """

    dist = ddp.launched_by_torchrun()
    if dist.enabled and config.task_partitions not in (1, dist.world_size):
        raise ValueError(f"task_partitions={config.task_partitions} but torchrun started {dist.world_size} ranks; "
                         "leave it at 1 (it becomes the world size)")
    if dist.enabled:
        config = TrainConfig(**{**config.__dict__, "task_partitions": dist.world_size})
    torch.manual_seed(config.seed)
    s = setup(config, dist)
    try:
        return _run_epochs(config, s, progress and dist.is_main)
    finally:
        ddp.shutdown(dist)


def _run_epochs(config: TrainConfig, s: Setup, progress: bool) -> TrainResult:
    from torch.utils.tensorboard import SummaryWriter  # heavy (~1 s): only when training runs, not on import

    main = s.dist.is_main
    if s.model.surrogate and main:
        log.warning("training on the SURROGATE encoder (random-init %s, not pretrained): numbers check "
                    "the pipeline, not DINO features", s.model.config.encoder.name)
    config.out.mkdir(parents=True, exist_ok=True)
    optimizer = torch.optim.AdamW(s.model.head.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    history = restore(config, s, optimizer)
    barrier(s.dist)  # every rank has read the previous run before rank 0 writes this one's files
    if main:
        saved = {**config.to_dict(), "resolved_recipe": resolved_recipe(config, s)}
        (config.out / "train_config.json").write_text(json.dumps(saved, indent=1) + "\n")
    best = max((h["val_accuracy"] for h in history if h["val_accuracy"] is not None), default=-1.0)
    writer = SummaryWriter(str(config.out / "tb")) if main else None
    for epoch in range(len(history) + 1, config.epochs + 1):
        t0 = time.perf_counter()
        losses = train_epoch(s, config, optimizer, epoch)
        seconds = time.perf_counter() - t0
        rec = {"epoch": epoch, "train_loss": mean_across_ranks(float(np.mean(losses)), s.dist, s.device),
               "val_accuracy": None, "pairs_per_s": config.pairs_per_epoch // config.batch_size * config.batch_size
               / seconds, "seconds": seconds, "losses": losses}
        history.append(rec)
        if not main:
            continue  # rank 0 validates, checkpoints and logs
        acc = rec["val_accuracy"] = validate(s)
        is_best = acc is not None and acc > best
        best = max(best, acc if acc is not None else best)
        s.model.config.training.val_accuracy = best if best >= 0 else None
        save_checkpoint(config, s, optimizer, history, is_best or (acc is None and epoch == config.epochs))
        writer.add_scalar("loss/train", rec["train_loss"], epoch)
        if acc is not None:
            writer.add_scalar("accuracy/val", acc, epoch)
        writer.add_scalar("speed/pairs_per_s", rec["pairs_per_s"], epoch)
        if progress:
            print(f"epoch {epoch}/{config.epochs}: loss {rec['train_loss']:.4f} val_acc "
                  f"{'-' if acc is None else f'{acc:.4f}'} ({rec['pairs_per_s']:.0f} pairs/s)", flush=True)
    if writer is not None:
        writer.close()
    barrier(s.dist)  # the last checkpoint is on disk before any rank returns
    return TrainResult(config.out, best if best >= 0 else None, history)

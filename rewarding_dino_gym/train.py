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

import argparse
import json
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from . import ddp
from .batches import TokenBatcher, compute_dtype, prefetch
from .compress import PCAProjection, cache_projection
from .dataset import Dataset, run_relative
from .ddp import barrier, launched_by_torchrun, mean_across_ranks, partition_rngs
from .embed import FeatureCache
from .encoders import ImageEncoder, SurrogateEncoderWarning, resolve_device
from .head import HeadConfig, RewardHead
from .losses import DEFAULT_TAU, pairwise_logistic_loss
from .model import RewardModel, RewardModelConfig
from .pairs import (
    AnalyticRewardSource,
    DemoOrderSource,
    PairBatch,
    PairSampler,
    PairSource,
    PreferenceFileSource,
    SparseSuccessSource,
    concat_batches,
    split_trajectories,
)
from .precision import add_precision_argument
from .presets import PRESETS, Preset, preset  # noqa: F401  (re-exported: train.preset is the public name)
from .provenance import Recipe, TrainingRecord
from .render import GRIPPER_CAMERA, RenderSpec
from .tasks import held_out_tasks, task_info
from .train_state import RESUME_KEYS, resolved_recipe, restore, save_checkpoint  # noqa: F401  (RESUME_KEYS re-exported)

log = logging.getLogger(__name__)


@dataclass
class TrainConfig:
    """What ``rdino train`` trains. Defaults are the paper's recipe except epochs (see presets)."""

    features: Path
    out: Path
    epochs: int = 12
    pairs_per_epoch: int = 100_000
    batch_size: int = 512
    lr: float = 3e-4
    weight_decay: float = 0.03
    tau: float = DEFAULT_TAU
    min_delta: float = 0.01
    lr_schedule: str = "constant"  # constant (paper) | cosine (decays to 5% over the run; for short runs)
    seed: int = 0
    val_fraction: float = 0.2
    val_pairs: int = 4096
    supervision: str = "analytic"  # analytic | sparse | demo | preferences
    preference_file: Path | None = None
    gripper_camera: str = GRIPPER_CAMERA
    second_views: tuple[str, ...] | None = None  # default: every cached camera but the gripper camera
    tasks: tuple[str, ...] | None = None  # default: every task of the dataset
    film_hidden: int = 128
    device: str = "auto"
    token_storage: str = "auto"  # resident (one tensor on the device) | memmap | auto (resident when it fits)
    precision: str = "auto"  # head autocast: bf16 on CUDA and CPUs with native bf16 | bf16 | fp32
    resume: bool = True
    preset: str | None = None
    # Task groups sampled with separate RNG streams, batch_size / task_partitions pairs each per batch. Under
    # torchrun it is the world size (one group per rank); a single process with the same value draws the same
    # global batches (see ddp.py).
    task_partitions: int = 1
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.features, self.out = Path(self.features), Path(self.out)
        if self.task_partitions < 1 or self.batch_size % self.task_partitions:
            raise ValueError(f"batch_size {self.batch_size} must be a multiple of task_partitions "
                             f"{self.task_partitions} (the ranks under torchrun)")
        if self.supervision not in ("analytic", "sparse", "demo", "preferences"):
            raise ValueError(f"unknown supervision {self.supervision!r}; use analytic, sparse, demo or preferences")
        if self.supervision == "preferences" and not self.preference_file:
            raise ValueError("supervision='preferences' needs preference_file (a CSV of labelled pairs)")
        if self.epochs < 1 or self.pairs_per_epoch < self.batch_size or self.batch_size < 1:
            raise ValueError(f"need epochs >= 1 and pairs_per_epoch >= batch_size >= 1, got {self.epochs}, "
                             f"{self.pairs_per_epoch}, {self.batch_size}")
        if self.lr_schedule not in ("constant", "cosine"):
            raise ValueError(f"unknown lr_schedule {self.lr_schedule!r}; use constant or cosine")
        if not 0 < self.val_fraction < 1:
            raise ValueError(f"val_fraction must be in (0, 1), got {self.val_fraction}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("features", "out", "preference_file"):
            d[k] = str(d[k]) if d[k] is not None else None
        return d


def make_source(config: TrainConfig, index: dict[str, np.ndarray]) -> PairSource:
    kind = config.supervision
    if kind == "analytic":
        return AnalyticRewardSource(index["reward_norm"], config.min_delta)
    if kind == "sparse":
        return SparseSuccessSource(index["success"].astype(bool))
    if kind == "demo":
        return DemoOrderSource(index["traj"], index["step"], index["policy"], index["success"].astype(bool))
    return PreferenceFileSource(config.preference_file, index["shard"], index["frame"])


# ------------------------------------------------------------------------------------------------- setup
@dataclass
class Setup:
    """Everything a training run holds between steps (built by :func:`setup`)."""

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
    projection: PCAProjection | None = None  # when the cache is PCA-compressed (model.head then takes k dims)


def _task_prompts(tasks: list[str]) -> tuple[list[tuple[str, str]], dict[int, list[int]]]:

    prompts: list[tuple[str, str]] = []
    per_task: dict[int, list[int]] = {}
    for ti, task in enumerate(tasks):
        per_task[ti] = []
        for p in task_info(task).prompts:  # training prompts only; held-out paraphrases stay unseen
            per_task[ti].append(len(prompts))
            prompts.append((task, p))
    return prompts, per_task


def _build_model(config: TrainConfig, cache: Any, second_views: list[str], device: Any) -> Any:
    import warnings

    enc_meta = cache.meta["encoder"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SurrogateEncoderWarning)  # the cache already says surrogate; logged below
        enc = ImageEncoder(enc_meta["name"], enc_meta["weights"], enc_meta["image_size"], seed=enc_meta["seed"],
                           device="cpu", model_kwargs=enc_meta["model_kwargs"])
    if enc.fingerprint != cache.fingerprint:
        raise ValueError(f"the encoder rebuilt from the cache's record has fingerprint {enc.fingerprint}, the cache "
                         f"was made with {cache.fingerprint}: the weights changed; re-run rdino embed")
    render = RenderSpec(**cache.meta["render"]).with_cameras([config.gripper_camera, second_views[0]])
    mcfg = RewardModelConfig(encoder_name=enc.name, encoder_weights=enc.weights, image_size=enc.image_size,
                             num_views=2, seed=config.seed, encoder_kwargs=enc.model_kwargs, render=render,
                             head=HeadConfig(film_hidden=config.film_hidden))
    model = RewardModel.from_config(mcfg, image_encoder=enc)
    if cache.meta.get("compression"):
        # trained on k-dim PCA tokens; model.config.head stays the full-token head the checkpoints fold into

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            model.head = RewardHead(HeadConfig(**{**model.config.head.to_dict(), "token_dim": cache.meta["dim"]}))
    model.head.to(device)
    return model


def training_task_list(asked: tuple[str, ...] | None, dataset_tasks: list[str]) -> list[str]:
    """The tasks to train on: those asked for by name, else the dataset's tasks less the catalogue's held-out ones.

    A held-out task (drawer-close-v3) is trained on only when named: a dataset collected with ``--tasks paper``
    holds it for evaluation, and training on it by default would leave the report without a held-out section.
    """

    if asked:
        named = [t for t in asked if t in held_out_tasks()]
        if named:
            log.warning("training on held-out task(s) %s because they were named in tasks", named)
        return list(asked)
    tasks = [t for t in dataset_tasks if t not in held_out_tasks()]
    if not tasks:
        raise ValueError(f"the dataset holds only held-out tasks {dataset_tasks}; name them in --tasks to train on "
                         "them anyway")
    return tasks


def setup(config: TrainConfig, dist: Any = None) -> Setup:
    """Everything training needs, with every bad config a clear error before the first step.

    ``dist``: the rank's :class:`~rewarding_dino_gym.ddp.DistInfo` under torchrun (default: a single process).
    """

    cache = FeatureCache(config.features)
    ds = Dataset(cache.meta["dataset"])
    if ds.num_frames != cache.meta["dataset_frames"]:
        raise ValueError(f"dataset {ds.root} changed since it was embedded ({ds.num_frames} vs "
                         f"{cache.meta['dataset_frames']} frames); re-run rdino embed")
    cache.check_camera(config.gripper_camera)
    second = list(config.second_views or [c for c in cache.cameras if c != config.gripper_camera])
    for c in second:
        cache.check_camera(c)
    tasks = training_task_list(config.tasks, ds.tasks)
    missing = [t for t in tasks if t not in ds.tasks]
    if missing:
        raise ValueError(f"task(s) {missing} are not in the dataset; it has {ds.tasks}")
    sampler, groups, val_batch, prompts, n_val = _samplers(config, ds, cache, tasks, second)
    dist = dist or ddp.DistInfo()
    device = ddp.device_for(dist, resolve_device(config.device))
    model = _build_model(config, cache, second, device)
    # through the model, so the head records the text encoder's fingerprint
    goals = torch.from_numpy(model.text_encoder.embed([p for _, p in prompts])).to(device)
    model.config.training, notes = _provenance(config, ds, cache, tasks, second, n_val)
    model.config.metadata.update(notes)

    dtype = compute_dtype(config.precision, device)
    # a rank reads only its own tasks' rows: memory-mapped, not the whole cache resident on every rank
    storage = "memmap" if dist.enabled and config.token_storage == "auto" else config.token_storage
    batcher = TokenBatcher(cache, config.gripper_camera, second, device, dtype, storage)
    val_batcher = TokenBatcher(cache, config.gripper_camera, second, device, torch.float32, "memmap", ring=1)

    projection = cache_projection(cache)
    if projection is not None:
        model.config.metadata["compression"] = {k: cache.meta["compression"][k]
                                                for k in ("method", "k", "full_dim", "slots", "explained_variance")}
    ddp.init_process_group(dist, device)
    return Setup(model, sampler, val_batch, batcher, goals, prompts, device, dtype, val_batcher, groups, dist,
                 ddp.wrap(model.head, dist, device), projection)


def _samplers(config: TrainConfig, ds: Dataset, cache: FeatureCache, tasks: list[str], second: list[str]
              ) -> tuple[PairSampler, list[PairSampler], PairBatch | None, list[tuple[int, str]], int]:
    """The training sampler (and its per-rank task groups), the fixed validation batch (held-out trajectories,
    analytic pairs), the prompt list, and how many frames validation holds."""
    ix = ds.index
    in_cache = np.zeros(ds.num_frames, bool)
    in_cache[cache.rows] = True
    val = split_trajectories(ix["traj"], ix["task"], ix["policy"], config.val_fraction, config.seed)
    prompts, task_prompts = _task_prompts(tasks)
    rows = {ti: np.flatnonzero(in_cache & ~val & (ix["task"] == ds.tasks.index(t))) for ti, t in enumerate(tasks)}
    task_of_row = np.full(ds.num_frames, -1)
    for ti, t in enumerate(tasks):
        task_of_row[ix["task"] == ds.tasks.index(t)] = ti
    source = make_source(config, ix)
    sampler = PairSampler(source, task_of_row, rows, task_prompts, second)
    groups = [sampler] if config.task_partitions == 1 else [
        PairSampler(source, task_of_row, {t: rows[t] for t in g}, task_prompts, second)
        for g in ddp.task_groups(sorted(rows), config.task_partitions)]
    val_source = AnalyticRewardSource(ix["reward_norm"], config.min_delta)
    val_rows = {ti: r for ti, t in enumerate(tasks)
                if val_source.has_pairs(r := np.flatnonzero(in_cache & val & (ix["task"] == ds.tasks.index(t))))}
    val_batch = (PairSampler(val_source, task_of_row, val_rows, task_prompts, second)
                 .sample(config.val_pairs, np.random.default_rng([config.seed, 99])) if val_rows else None)
    return sampler, groups, val_batch, prompts, int(val.sum())


def _provenance(config: TrainConfig, ds: Any, cache: Any, tasks: list[str], second: list[str],
                n_val: int) -> tuple[Any, dict[str, Any]]:
    """The typed training record later stages read, and free-form notes for people."""
    from dataclasses import fields

    record = TrainingRecord(
        tasks=list(tasks), prompts={t: list(task_info(t).prompts) for t in tasks},
        held_out_prompts={t: list(task_info(t).held_out_prompts) for t in tasks}, second_view_choices=list(second),
        recipe=Recipe(**{f.name: getattr(config, f.name) for f in fields(Recipe)}), supervision=config.supervision)
    notes = {"dataset": run_relative(ds.root, config.out), "dataset_frames": ds.num_frames,
             "training_rows": int(len(cache.rows)) - n_val,
             "surrogate_encoder": bool(cache.meta["encoder"]["surrogate"])}
    return record, notes


# ------------------------------------------------------------------------------------------------- loop
def _scores(s: Setup, batch: PairBatch, tokens: Any, autocast: bool = True) -> Any:
    goal = s.goals[torch.from_numpy(np.concatenate([batch.prompt, batch.prompt])).to(s.device)]
    head = s.forward if s.forward is not None and s.model.head.training else s.model.head
    with torch.autocast(s.device.type, dtype=torch.bfloat16, enabled=autocast and s.dtype == torch.bfloat16):
        out = head(tokens, goal).float()
    return out[: len(batch.better)], out[len(batch.better) :]


def validate(s: Setup, batch_size: int = 512) -> float | None:
    """Pairwise accuracy on the fixed validation pairs (held-out trajectories, analytic rewards).

    Also stores the 5th/95th percentiles of the validation scores in the model's metadata: the shaping
    wrapper maps raw scores (arbitrary scale) to ~[0, 1] with them.

    Scored as deployed: float32, from the cache's float16 tokens. bfloat16 scores (training's autocast) flip
    pairs whose reward differs by 1-2% and cost ~0.05 validation accuracy, although training itself is unharmed.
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
    """lr at a global step; a pure function of the step, so resuming needs no scheduler state."""
    if config.lr_schedule == "constant":
        return config.lr
    return float(config.lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * min(step / max(total, 1), 1.0)))))


def train_epoch(s: Setup, config: TrainConfig, optimizer: Any, epoch: int) -> list[float]:
    from tqdm import tqdm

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
    out: Path
    best_val_accuracy: float | None
    history: list[dict[str, Any]]


def train(config: TrainConfig, progress: bool = True) -> TrainResult:
    """Train (or resume) to ``config.epochs``; returns the best validation accuracy and the history.

    Under ``torchrun`` every rank runs this; see :mod:`rewarding_dino_gym.ddp`.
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
    from torch.utils.tensorboard import SummaryWriter

    main = s.dist.is_main
    if s.model.surrogate and main:
        log.warning("training on the SURROGATE encoder (random-init ViT, not pretrained DINOv3): numbers check "
                    "the pipeline, not DINO features")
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


# ------------------------------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("features", type=Path, help="feature cache directory (rdino embed)")
    p.add_argument("--out", type=Path, required=True, help="run directory (re-run to resume)")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="the preset's recipe and tasks (default: cpu-small's recipe on the dataset's training tasks)")
    p.add_argument("--epochs", type=int, default=None)
    p.add_argument("--pairs-per-epoch", type=int, default=None)
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--lr", type=float, default=None, help="default: the preset's (paper 3e-4, cpu-small 1e-3)")
    p.add_argument("--weight-decay", type=float, default=TrainConfig.weight_decay)
    p.add_argument("--tau", type=float, default=TrainConfig.tau)
    p.add_argument("--lr-schedule", choices=["constant", "cosine"], default=None,
                   help="default: the preset's (paper: constant, cpu-small: cosine)")
    p.add_argument("--seed", type=int, default=TrainConfig.seed)
    p.add_argument("--supervision", choices=["analytic", "sparse", "demo", "preferences"],
                   default=TrainConfig.supervision)
    p.add_argument("--preference-file", type=Path, default=None)
    p.add_argument("--tasks", nargs="+", default=None,
                   help="default: the preset's tasks with --preset, else the dataset's tasks less held-out ones "
                        "(a held-out task is trained on only when named here)")
    p.add_argument("--second-views", nargs="+", default=None)
    p.add_argument("--device", default=TrainConfig.device)
    p.add_argument("--token-storage", choices=["auto", "resident", "memmap"], default=TrainConfig.token_storage,
                   help="resident: the cache as one 16-bit tensor on the device; memmap: read per batch; "
                        "auto: resident when it fits half the free memory")
    p.add_argument("--in-ram", action="store_true", help="same as --token-storage resident")
    add_precision_argument(p)
    p.add_argument("--task-partitions", type=int, default=TrainConfig.task_partitions,
                   help="task groups with their own RNG streams; under torchrun the world size (reproduce a "
                        "torchrun run in one process with the same value)")
    p.add_argument("--no-resume", action="store_true")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    pre = preset(args.preset or "cpu-small")
    tasks = tuple(args.tasks) if args.tasks else (pre.tasks if args.preset else None)
    return TrainConfig(features=args.features, out=args.out, epochs=args.epochs or pre.epochs,
                       pairs_per_epoch=args.pairs_per_epoch or pre.pairs_per_epoch,
                       batch_size=args.batch_size or pre.batch_size, lr=args.lr or pre.lr,
                       weight_decay=args.weight_decay, tau=args.tau, lr_schedule=args.lr_schedule or pre.lr_schedule,
                       seed=args.seed, supervision=args.supervision,
                       preference_file=args.preference_file, tasks=tasks,
                       second_views=tuple(args.second_views) if args.second_views else None, device=args.device,
                       token_storage="resident" if args.in_ram else args.token_storage, precision=args.precision,
                       resume=not args.no_resume, preset=args.preset or "cpu-small",
                       task_partitions=args.task_partitions)


def run(args: argparse.Namespace) -> int:

    result = train(config_from_args(args))
    if not launched_by_torchrun().is_main:
        return 0
    acc = "-" if result.best_val_accuracy is None else f"{result.best_val_accuracy:.4f}"
    print(f"best validation pairwise accuracy {acc}; model in {result.out / 'best'}")
    return 0

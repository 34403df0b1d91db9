"""``TrainConfig``: what ``rdino train`` trains (the recipe, the data, the outputs), and the one default recipe.

Split from :mod:`.loop` (which re-exports it) so that the loop module holds the training itself.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, get_args

from rewarding_dino_gym.common.defaults import DEFAULT_MIN_DELTA, DEFAULT_TAU
from rewarding_dino_gym.model.precision import Precision
from rewarding_dino_gym.training.pairs import check_policy_share
from rewarding_dino_gym.training.presets import PRESETS, Preset, preset

Supervision = Literal["analytic", "sparse", "demo", "preferences"]
LrSchedule = Literal["constant", "cosine"]
TokenStorage = Literal["auto", "resident", "memmap"]

#: The preset whose recipe a run without one gets (library and CLI alike): the one default recipe.
DEFAULT_PRESET = "cpu-small"


def _resume(**metadata: Any) -> dict[str, Any]:
    """Field metadata of a setting a resumed run must share with the run it continues (train_state.resume_keys)."""
    return {"resume": True, **metadata}


@dataclass
class TrainConfig:
    """What ``rdino train`` trains.

    Attributes:
        features: feature cache directory (rdino embed).
        out: run directory (re-run to resume).
        epochs: epochs to train; None: the preset's.
        pairs_per_epoch: pairs drawn per epoch (its steps: pairs_per_epoch // batch_size); None: the preset's.
        batch_size: pairs per optimiser step; None: the preset's.
        lr: the AdamW learning rate (the peak of a cosine schedule); None: the preset's.
        lr_schedule: constant | cosine (decays to 5% of lr); None: the preset's.
        weight_decay: AdamW weight decay (paper 0.03).
        tau: RankNet temperature (paper 2).
        min_delta: analytic pairs need |reward difference| >= this (normalised reward).
        policy_share: analytic pairs only: the share of each task's training frames drawn from its saved-policy
            episodes (rdino collect --policies), in tasks that have them, e.g. 0.3; None: every kept frame is
            equally likely (the paper's sampling). Validation pairs stay uniform.
        seed: seeds the head, the pairs and the validation split.
        val_fraction: share of trajectories held out for validation (by trajectory, per task and policy kind).
        val_pairs: validation pairs (fixed for the run).
        supervision: analytic (paper) | sparse | demo | preferences (a CSV of labelled pairs).
        preference_file: the CSV for supervision=preferences.
        gripper_camera: the camera of view slot 0 (default: the dataset's, its RenderSpec.gripper_camera:
            gripperPOV for Meta-World and pick-cube, a task spec's own for a user's env).
        second_views: cameras view slot 1 is drawn from (default: every cached camera but the gripper camera).
        tasks: tasks to train on (default: the preset's with --preset, else the dataset's tasks less held-out
            ones; a held-out task is trained on only when named here).
        film_hidden: width of the FiLM generator's hidden layer.
        device: auto picks CUDA when present.
        token_storage: resident (the cache as one 16-bit tensor on the device) | memmap (read per batch) | auto
            (resident when it fits half the free memory).
        precision: the head's autocast: auto (bf16 where the device runs it natively) | bf16 | fp32 | int8 (the
            image encoder's only: the head trains in fp32). The head records its cache's precision in
            ``metadata.embedding_precision``.
        resume: continue the run in out if there is one.
        preset: whose recipe fills the recipe fields left None (default cpu-small; rdino train --preset also
            takes the preset's tasks).
        task_partitions: task groups sampled with separate RNG streams (batch_size / task_partitions pairs each
            per batch); under torchrun the world size, and a single process with the same value draws the same
            global batches (see ddp.py).
        metadata: free-form notes copied into the model config.

    Raises:
        ValueError: batch_size is not a multiple of task_partitions, an unknown supervision or lr_schedule,
            supervision='preferences' without preference_file, epochs < 1, pairs_per_epoch < batch_size,
            batch_size < 1, policy_share outside (0, 1) or with another supervision than analytic, val_fraction
            outside (0, 1), or an unknown preset.

    Example:
        >>> c = TrainConfig(features="runs/features", out="runs/head")
        >>> c.preset, c.epochs, c.pairs_per_epoch, c.lr_schedule
        ('cpu-small', 16, 32768, 'cosine')
    """

    features: Path
    out: Path
    epochs: int | None = field(default=None, metadata=_resume())
    pairs_per_epoch: int | None = field(default=None, metadata=_resume())
    batch_size: int | None = field(default=None, metadata=_resume())
    lr: float | None = field(default=None, metadata=_resume())
    lr_schedule: LrSchedule | None = field(default=None, metadata=_resume())
    weight_decay: float = field(default=0.03, metadata=_resume())
    tau: float = field(default=DEFAULT_TAU, metadata=_resume())
    min_delta: float = field(default=DEFAULT_MIN_DELTA, metadata=_resume())
    policy_share: float | None = field(default=None, metadata=_resume())
    seed: int = field(default=0, metadata=_resume())
    val_fraction: float = field(default=0.2, metadata=_resume())
    val_pairs: int = 4096
    supervision: Supervision = field(default="analytic", metadata=_resume())
    preference_file: Path | None = None
    gripper_camera: str | None = field(default=None, metadata=_resume())
    second_views: tuple[str, ...] | None = field(default=None, metadata=_resume())
    tasks: tuple[str, ...] | None = field(default=None, metadata=_resume())
    film_hidden: int = field(default=128, metadata=_resume())
    device: str = "auto"
    token_storage: TokenStorage = "auto"
    precision: Precision = "auto"
    resume: bool = True
    preset: str | None = field(default=None, metadata={"choices": sorted(PRESETS)})
    task_partitions: int = field(default=1, metadata=_resume())
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.features, self.out = Path(self.features), Path(self.out)
        self.preset = self.preset or DEFAULT_PRESET
        recipe = preset(self.preset)
        for name in PRESET_RECIPE:
            if getattr(self, name) is None:
                setattr(self, name, getattr(recipe, name))
        if self.task_partitions < 1 or self.batch_size % self.task_partitions:
            raise ValueError(f"batch_size {self.batch_size} must be a multiple of task_partitions "
                             f"{self.task_partitions} (the ranks under torchrun)")
        if self.supervision not in get_args(Supervision):
            raise ValueError(f"unknown supervision {self.supervision!r}; use one of {get_args(Supervision)}")
        if self.supervision == "preferences" and not self.preference_file:
            raise ValueError("supervision='preferences' needs preference_file (a CSV of labelled pairs)")
        if self.epochs < 1 or self.pairs_per_epoch < self.batch_size or self.batch_size < 1:
            raise ValueError(f"need epochs >= 1 and pairs_per_epoch >= batch_size >= 1, got {self.epochs}, "
                             f"{self.pairs_per_epoch}, {self.batch_size}")
        if self.lr_schedule not in get_args(LrSchedule):
            raise ValueError(f"unknown lr_schedule {self.lr_schedule!r}; use one of {get_args(LrSchedule)}")
        check_policy_share(self.policy_share)
        if self.policy_share is not None and self.supervision != "analytic":
            raise ValueError(f"policy_share={self.policy_share} needs supervision='analytic' (got "
                             f"{self.supervision!r}); leave it None to draw frames uniformly")
        if not 0 < self.val_fraction < 1:
            raise ValueError(f"val_fraction must be in (0, 1), got {self.val_fraction}")

    def to_dict(self) -> dict[str, Any]:
        """The config as ``train_config.json`` records it.

        Returns:
            Its fields, the paths as strings.
        """
        d = asdict(self)
        for k in ("features", "out", "preference_file"):
            d[k] = str(d[k]) if d[k] is not None else None
        return d


#: The recipe fields a preset fills (those a :class:`Preset` and a :class:`TrainConfig` share, tasks aside: a
#: preset's tasks apply only when it is named).
PRESET_RECIPE: tuple[str, ...] = tuple(f.name for f in fields(TrainConfig)
                                       if f.name in {g.name for g in fields(Preset)} and f.name != "tasks")

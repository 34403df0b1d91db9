"""What a trained head records about its training that later stages read: typed, versioned.

Shaping reads the score percentiles (to map raw scores to ~[0, 1]) and the training tasks and prompts (to warn
outside them); evaluation reads the second-view choices, the tasks and the RankNet temperature. These are fields
of :class:`TrainingRecord` in the model config (``config.training``), not keys of the free-form ``metadata``
dict, which keeps only what no code reads (dataset paths, history, compression notes).

``config.json`` format versions: 1 (before 0.2) kept all of it in ``metadata``; 2 (0.2) flattened the image
encoder into top-level fields (``encoder_name``, ``encoder_weights``, ``image_size``, ``encoder_kwargs``,
``encoder_fingerprint``, ``surrogate``, ``surrogate_recipe``) and one ``seed`` that seeded the surrogate and the
head; 3 records the whole :class:`~.encoders.EncoderSpec` under ``encoder`` (family, weights format, numerics and
its own seed included). :func:`upgrade_config` converts an older config on load (a format-2 encoder becomes the
spec it was: the legacy family DINOv3, fp32, the seed of both), and a version newer than this library's is
refused with the fix.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from rewarding_dino_gym.tasks.spec import TaskSpec

CONFIG_FORMAT_VERSION = 3
# format-1 metadata keys that became TrainingRecord fields
_V1_KEYS = ("tasks", "prompts", "held_out_prompts", "second_view_choices", "score_percentiles", "recipe",
            "supervision", "val_accuracy")
#: format-2 (0.2) top-level keys that became the encoder record's fields (format 3: ``config["encoder"]``)
LEGACY_ENCODER_FIELDS: dict[str, str] = {
    "encoder_name": "name", "encoder_weights": "weights", "image_size": "image_size", "encoder_kwargs": "model_kwargs",
    "encoder_fingerprint": "fingerprint", "surrogate": "surrogate", "surrogate_recipe": "surrogate_recipe"}


@dataclass
class Recipe:
    """The training recipe as resolved (``rdino train``'s config, its preset's values filled in).

    Attributes:
        epochs: epochs trained.
        pairs_per_epoch: pairs drawn per epoch.
        batch_size: pairs per optimiser step.
        lr: the AdamW learning rate (peak, with a schedule).
        lr_schedule: ``constant`` or ``cosine``.
        weight_decay: the AdamW weight decay.
        tau: the RankNet temperature (evaluation calibrates from it).
        min_delta: the smallest normalised reward difference of an analytic pair.
        seed: the run's seed (head, pairs, validation split).
        preset: the preset whose recipe filled the fields left None.
        policy_share: the share of training frames drawn from saved-policy episodes; None (uniform frames) is left
            out of ``to_dict``, so older records stay byte-equal.
    """

    epochs: int | None = None
    pairs_per_epoch: int | None = None
    batch_size: int | None = None
    lr: float | None = None
    lr_schedule: str | None = None
    weight_decay: float | None = None
    tau: float | None = None
    min_delta: float | None = None
    seed: int | None = None
    preset: str | None = None
    policy_share: float | None = None  # None (uniform frames) is left out of to_dict: older records stay byte-equal


@dataclass
class TrainingRecord:
    """What the head was trained on, as later stages read it.

    Attributes:
        tasks: training tasks.
        prompts: per task, the training prompts.
        held_out_prompts: per task, unseen paraphrases (for evaluation, never trained on).
        second_view_choices: cameras the second view slot was drawn from.
        score_percentiles: 5th/95th percentiles of validation scores; the shaping wrapper normalises with them.
        recipe: the resolved training recipe (tau is the RankNet temperature evaluation calibrates from).
        supervision: analytic | sparse | demo | preferences.
        val_accuracy: best validation pairwise accuracy.
        task_specs: the :class:`~rewarding_dino_gym.tasks.spec.TaskSpec` of each training task outside the
            catalogue (a user's own env), so the head can make its env and success test again
            (:func:`~rewarding_dino_gym.registration.register_task`); left out of ``to_dict`` when empty, so older
            records stay byte-equal.

    Raises:
        ValueError: ``score_percentiles`` is not ``[p5, p95]`` with ``p5 <= p95``.

    Example:
        >>> r = TrainingRecord(tasks=["drawer-open-v3"], score_percentiles=[0.1, 2], recipe={"epochs": 3})
        >>> r.recipe.epochs, r.score_percentiles, "task_specs" in r.to_dict()
        (3, [0.1, 2.0], False)
    """

    tasks: list[str] = field(default_factory=list)
    prompts: dict[str, list[str]] = field(default_factory=dict)
    held_out_prompts: dict[str, list[str]] = field(default_factory=dict)
    second_view_choices: list[str] = field(default_factory=list)
    score_percentiles: list[float] | None = None
    recipe: Recipe = field(default_factory=Recipe)
    supervision: str | None = None
    val_accuracy: float | None = None
    task_specs: dict[str, TaskSpec] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # read back from a head's config.json: data, whose code resolves only with trust (common.trust)
        self.task_specs = {k: v if isinstance(v, TaskSpec) else TaskSpec.from_record(
            v, "a head's config.json (training.task_specs)") for k, v in dict(self.task_specs).items()}
        if isinstance(self.recipe, dict):
            known = {f.name for f in fields(Recipe)}
            self.recipe = Recipe(**{k: v for k, v in self.recipe.items() if k in known})
        if self.score_percentiles is not None:
            p = [float(x) for x in self.score_percentiles]
            if len(p) != 2 or not p[0] <= p[1]:
                raise ValueError(f"score_percentiles must be [p5, p95] with p5 <= p95, got {self.score_percentiles}")
            self.score_percentiles = p

    def to_dict(self) -> dict[str, Any]:
        """The record as ``config.json`` holds it (``config["training"]``).

        Returns:
            A JSON-able dict; ``task_specs`` only when there are some (each as ``TaskSpec.to_dict()``) and the
            recipe's ``policy_share`` only when set.
        """
        d = asdict(self)
        del d["task_specs"]
        if self.recipe.policy_share is None:
            del d["recipe"]["policy_share"]
        if self.task_specs:
            d["task_specs"] = {k: v.to_dict() for k, v in self.task_specs.items()}
        return d


def upgrade_config(d: dict[str, Any]) -> dict[str, Any]:
    """A ``config.json`` dict in the current format: format 1 moves its metadata keys into ``training``, formats
    1-2 their flat encoder fields into ``encoder``.

    Args:
        d: a ``config.json`` as read (not modified). Without ``format_version`` it is format 1, or the current
            format when it holds the whole encoder under ``encoder`` (a config's own ``to_dict()``).

    Returns:
        A copy in format :data:`CONFIG_FORMAT_VERSION`, without ``format_version``.

    Raises:
        ValueError: the format version is newer than this library's.

    Example:
        >>> upgrade_config({"format_version": 2, "encoder_name": "vit_small_patch16_dinov3.lvd1689m",
        ...                 "image_size": 64, "seed": 1})["encoder"]
        {'name': 'vit_small_patch16_dinov3.lvd1689m', 'image_size': 64, 'seed': 1}
    """
    # no version: a file of format 1, or (with the whole encoder under one key) a config's own to_dict()
    version = int(d.get("format_version", CONFIG_FORMAT_VERSION if isinstance(d.get("encoder"), dict) else 1))
    if version > CONFIG_FORMAT_VERSION:
        raise ValueError(f"this config.json has format version {version}, newer than this library's "
                         f"{CONFIG_FORMAT_VERSION}: upgrade rewarding_dino_gym (pip install -U rewarding_dino_gym)")
    out = {k: v for k, v in d.items() if k != "format_version"}
    if version == 1:
        meta = dict(out.get("metadata") or {})
        out["training"] = {k: meta.pop(k) for k in _V1_KEYS if k in meta}
        out["metadata"] = meta
    if version <= 2:
        # EncoderSpec.from_dict reads a record without family/format/numerics as the legacy family, fp32
        out["encoder"] = {new: out.pop(old) for old, new in LEGACY_ENCODER_FIELDS.items() if old in out}
        if "seed" in out:
            out["encoder"]["seed"] = out["seed"]  # one seed seeded the surrogate and the head before format 3
    return out

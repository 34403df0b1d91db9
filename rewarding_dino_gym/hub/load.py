"""A reward head for a task, loaded once per process, with the warnings a user must see.

The registered ids, :func:`rewarding_dino_gym.make_shaped`, :func:`rewarding_dino_gym.make_shaped_vec`, the
examples and any script that picks a head for a task go through :func:`model_for_task`:

* one :class:`~rewarding_dino_gym.model.reward_model.RewardModel` per (head, device, precision, encoder weights)
  per process, however it is named (a folder, a shipped head's name, a hub repo; a str or a path);
* a :class:`~rewarding_dino_gym.common.warning_types.SurrogateHeadWarning`, once per head per process, when the
  head was trained on the seeded random-init surrogate encoder rather than pretrained weights;
* an :class:`~rewarding_dino_gym.common.warning_types.OutsideTrainingWarning` when the task is not one of the
  head's training tasks (with the default head it also says which shipped head covers the task, if any).

Loading prints nothing: the text encoder's progress bar is off while a head loads.

This is the high side of :mod:`rewarding_dino_gym.hub` (it builds models); :mod:`.registry` and :mod:`.resolve`
are the low side that the model code itself uses.
"""

from __future__ import annotations

import os
import warnings
from functools import lru_cache
from typing import TYPE_CHECKING

from rewarding_dino_gym._deprecated import user_stacklevel
from rewarding_dino_gym.common.warning_types import RUNBOOK, SurrogateEncoderWarning, SurrogateHeadWarning
from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS, default_head, head_from_env, read_registry
from rewarding_dino_gym.tasks.catalogue import get_task
from rewarding_dino_gym.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from rewarding_dino_gym.model.reward_model import RewardModel

# heads this process has warned about (resolved folders): the surrogate warning is said once per head
_WARNED_SURROGATE: set[str] = set()


def load_head(head: str | os.PathLike, device: str = "cpu", precision: str = "auto",
              encoder_weights: str | None = None) -> RewardModel:
    """The :class:`~rewarding_dino_gym.model.reward_model.RewardModel` of ``head``, one per process.

    Args:
        head: a model directory, a shipped head's registry name (``rdino heads list``) or a hub repo
            (``user/repo``, ``hf-hub:user/repo@rev``: :mod:`rewarding_dino_gym.hub.resolve`).
        device: where the encoder and head run (``"cpu"``, ``"cuda"``, ``"auto"``).
        precision: the encoder's (``"auto"``: bf16 autocast where the device runs it natively; else, on a CPU, ONNX
            Runtime int8 for a surrogate-encoder head when the fast extra is installed; else fp32. ``"fp32"``: exact
            float32 tokens; ``"int8"``: :mod:`rewarding_dino_gym.model.fast_inference`). The head runs in fp32.
        encoder_weights: this machine's copy of the head's image encoder weights (default: what the head
            recorded); the fingerprint check still refuses weights that are not the ones it was trained on.

    Returns:
        The model, in eval mode; the same object for the same arguments, however they are spelled.

    Raises:
        FileNotFoundError: ``head`` is neither a model directory nor a hub repo this machine can fetch.
        rewarding_dino_gym.model.reward_model.EncoderMismatchError: the encoder weights found are not the
            ones the head was trained on.

    Warns:
        SurrogateHeadWarning: once per head per process, when the head was trained on the surrogate encoder.
    """
    model = _load_head(str(head), str(device), str(precision), None if encoder_weights is None
                       else str(encoder_weights))
    warn_if_surrogate(model, str(head))
    return model


@lru_cache(maxsize=4)
def _load_head(head: str, device: str, precision: str, encoder_weights: str | None) -> RewardModel:
    from rewarding_dino_gym.hub.resolve import resolve_head  # heavy: huggingface_hub; import registers ids only
    from rewarding_dino_gym.model.reward_model import RewardModel  # heavy: torch; import registers ids only

    path = resolve_head(head)
    if not (path / "config.json").is_file():
        raise FileNotFoundError(f"head={head!r} is not a model directory (no config.json); pass a directory "
                                "written by rdino train / save_pretrained, or a hub repo pushed by rdino heads push")
    with warnings.catch_warnings():
        # the surrogate encoder's own build warning: warn_if_surrogate says it once, for the head, instead
        warnings.simplefilter("ignore", SurrogateEncoderWarning)
        model = RewardModel.from_pretrained(path, device=device, encoder_weights=encoder_weights)
    # the one rule (precision.resolve_encoder_numerics) for this encoder's device and weights; int8 is made lazily
    model.image_encoder.precision = precision
    return model


def warn_if_surrogate(model: RewardModel, head: str) -> bool:
    """Warn, once per head per process, when a model was trained on the seeded random-init surrogate encoder.

    Args:
        model: the loaded model.
        head: how the head was named (a path counts by its absolute path, so two spellings warn once).

    Returns:
        Whether it warned.

    Warns:
        SurrogateHeadWarning: the model's encoder is the surrogate, and this head has not been warned about yet.
    """
    if not model.config.surrogate:
        return False
    key = os.path.abspath(head) if os.path.exists(head) else head
    if key in _WARNED_SURROGATE:
        return False
    _WARNED_SURROGATE.add(key)
    from rewarding_dino_gym.model.families import get_family  # torch is loaded already: a model is

    title = get_family(model.config.encoder.family).title
    warnings.warn(f"the reward head {head!r} was trained on the seeded random-init SURROGATE encoder, not "
                  f"pretrained {title}: its rewards check the pipeline, not the value of its features. A real head "
                  f"needs the {title} weights (runbook: {RUNBOOK}, docs/guides/real-dinov3.md). Silence this with "
                  "warnings.filterwarnings('ignore', category=rewarding_dino_gym.SurrogateHeadWarning).",
                  SurrogateHeadWarning, stacklevel=user_stacklevel())
    return True


@lru_cache(maxsize=1)
def shipped_coverage() -> dict[str, list[str]]:
    """The training tasks of each shipped head, from the registry (read once per process).

    Returns:
        Head name -> its training tasks; ``{}`` when the package ships no registry.
    """
    try:
        models = read_registry(PACKAGE_WEIGHTS)["models"]
    except FileNotFoundError:
        return {}
    return {name: list(e["tasks"]) for name, e in models.items()}


def coverage_note(task: str) -> str:
    """One sentence on which shipped heads were trained on a task, or that none was.

    Args:
        task: a task name.

    Returns:
        The sentence (the outside-training warning appends it).

    Example:
        >>> coverage_note("drawer-open-v3").startswith("Shipped heads trained on drawer-open-v3: ")
        True
    """
    heads = [name for name, tasks in shipped_coverage().items() if task in tasks]
    if heads:
        return f"Shipped heads trained on {task}: {', '.join(heads)}."
    return (f"NO shipped head was trained on {task}: with the default head its potential is untrained noise; pass "
            "head=DIR (a head trained on this task: rdino collect/embed/train) or potential='analytic'.")


def model_for_task(task: str | TaskSpec, head: str | os.PathLike | None = None, device: str = "cpu",
                   precision: str = "auto", encoder_weights: str | None = None) -> RewardModel:
    """The reward model to shape ``task`` with, loaded once per process (:func:`load_head`).

    Args:
        task: a catalogue task's name (``"drawer-open-v3"``) or a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec`.
        head: a model directory, a shipped head's name or a hub repo; None: ``$RDINO_HEAD``, else the shipped
            default head.
        device: where the model runs.
        precision: the encoder's (``"auto"``, ``"bf16"``, ``"fp32"``, ``"int8"``: :func:`load_head`).
        encoder_weights: this machine's copy of the head's encoder weights (default: what the head recorded).

    Returns:
        The model (shared by every env made in this process with the same arguments).

    Warns:
        SurrogateHeadWarning: once per head, for a head trained on the surrogate encoder.
        OutsideTrainingWarning: once, when ``task`` is not one of the head's training tasks; with the default
            head it also names the shipped heads that cover the task (:func:`coverage_note`).
    """
    from rewarding_dino_gym.shaping.pbrs import warn_outside_training  # heavy: torch, MuJoCo; import registers ids only

    task = get_task(task).name
    default = head is None and head_from_env() is None
    model = load_head(str(head or default_head()), device, precision, encoder_weights)
    warn_outside_training(model, task=task, note=coverage_note(task) if default else None)
    return model

"""What an encoder family is (:class:`EncoderFamily`) and the weight loading every family shares.

A family (DINOv3, DINOv2, ...) is one module of this package, as timm keeps one file per model family with its own
checkpoint filter. It owns its timm model names, its published weight formats (:class:`WeightsFormat`: how to
recognise each from its keys and turn it into the timm state dict), its surrogate rules (which parameter gets which
seeded values), its hub ids and its default weights source. This module holds what they share: reading a weights
source (a file, a directory, a hub repo, Meta's torch.hub URL) into tensors, and the strict load.

Sources: a ``.safetensors`` file, a ``.pth``/``.pt``/``.bin`` file (read with ``torch.load(weights_only=True)``:
tensors only, never arbitrary pickled objects), a directory holding one (a ``save_pretrained`` directory or a hub
snapshot), a hub repo id ``hf-hub:owner/name[@revision]`` downloaded through ``huggingface_hub`` into its cache
(``$HF_TOKEN``, ``HF_HUB_OFFLINE`` and revision pinning honoured), or ``torch-hub``: Meta's release file in torch.hub's
checkpoint folder (``$TORCH_HOME/hub/checkpoints``), downloaded there first unless ``HF_HUB_OFFLINE`` is set.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from huggingface_hub import snapshot_download
from safetensors.torch import load_file

from rewarding_dino_gym.hub.repo_ids import hub_repo

StateDict = dict[str, torch.Tensor]
#: a surrogate rule: ("uniform", bound) or ("constant", value) for one parameter (see :mod:`..surrogate`)
Rule = tuple[str, float]
WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")
TORCH_HUB_SOURCE = "torch-hub"


class WeightsFormatError(ValueError):
    """A weights source in none of a family's formats, or one that does not fit the architecture built."""


@dataclass
class LoadReport:
    """What a load did.

    Attributes:
        format: the source's format (a :class:`WeightsFormat` name: ``timm``, ``meta``, ``transformers``, ...).
        path: the weights file's name (no folder: records name nothing of the machine).
        dropped: the source's keys dropped on purpose (sorted), e.g. zero q/v biases the architecture has no place
            for.
    """

    format: str
    path: str
    dropped: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class WeightsFormat:
    """One published layout of a family's weights.

    Attributes:
        name: what records call it (``timm``, ``meta``, ``transformers``, ``torch-hub``).
        where: one phrase for error messages: where such files come from.
        detect: whether a state dict is in this layout (from its keys only, never the file name).
        convert: ``(state dict, timm model, file path) -> (timm state dict, keys dropped on purpose)``; None: the
            keys are timm's already.
    """

    name: str
    where: str
    detect: Callable[[StateDict], bool]
    convert: Callable[[StateDict, torch.nn.Module, Path], tuple[StateDict, list[str]]] | None = None


@dataclass(frozen=True)
class EncoderFamily:
    """One encoder family: everything the rest of the library asks about an encoder, by family.

    Attributes:
        name: the id records carry (``dinov3``).
        title: how messages write it (``DINOv3``).
        default_model: the timm model name used when none is given.
        model_pattern: regular expression of the timm model names the family owns (matched against the name
            without its ``.tag``).
        formats: the published weight layouts, tried in order.
        surrogate_rule: the family's own surrogate rules, asked first for every parameter: a :data:`Rule`, or None
            for the shared rules of :mod:`..surrogate` (LayerNorm, Linear, Conv2d).
        surrogate_recipe: version of the family's surrogate recipe; a change of its rules or stream bumps it.
        surrogate_stream: the key prefix of the family's portable random streams (``<stream>/<seed>/<parameter>``).
        withdrawn_recipes: older recipe versions and why their heads cannot load.
        weights_env_var: the environment variable naming this family's weights (the default weights source).
        transformers_repos: timm model name -> the transformers release on the Hugging Face hub.
        transformers_model_type: the ``model_type`` of that release's ``config.json``.
        native_img_size: the ``img_size`` timm builds the model with when its position embeddings are learned at a
            fixed grid (DINOv2: 518, the 37x37 grid of every published checkpoint): other image sizes interpolate
            them at each forward pass, as the reference implementations do. None: build at the image size (RoPE).
    """

    name: str
    title: str
    default_model: str
    model_pattern: str
    formats: tuple[WeightsFormat, ...]
    surrogate_rule: Callable[[torch.nn.Module, str, torch.Tensor], Rule | None]
    surrogate_recipe: int
    surrogate_stream: str
    weights_env_var: str
    transformers_model_type: str
    transformers_repos: dict[str, str] = field(default_factory=dict)
    withdrawn_recipes: dict[int, str] = field(default_factory=dict)
    native_img_size: int | None = None

    def owns(self, model: str) -> bool:
        """Whether the family owns a timm model name.

        Args:
            model: a timm model name, with or without its ``.tag``.

        Returns:
            True when the name without its tag matches ``model_pattern``.
        """
        return re.fullmatch(self.model_pattern, model.split(".")[0]) is not None

    def patch_size(self, model: str) -> int:
        """The patch side of a model name the family owns.

        Args:
            model: a timm model name (``vit_small_patch14_dinov2`` -> 14).

        Returns:
            The patch side in pixels.

        Raises:
            ValueError: the name has no ``patchNN`` part.
        """
        m = re.search(r"patch(\d+)", model)
        if not m:
            raise ValueError(f"{model!r} names no patch size (…_patchNN_…); {self.title} models: {self.model_pattern}")
        return int(m.group(1))

    def hub_ids(self, model: str) -> dict[str, str]:
        """Where a model's published weights are.

        Args:
            model: a timm model name with its tag (``vit_small_patch14_dinov2.lvd142m``).

        Returns:
            ``timm`` (timm's hub repo, always), ``transformers`` (the official transformers release, where one is
            known) and ``torch-hub`` (Meta's release URL, as timm's pretrained config has it, where it has one).
        """
        ids = {"timm": "timm/" + model}
        if model in self.transformers_repos:
            ids["transformers"] = self.transformers_repos[model]
        url = _release_url(model)
        if url:
            ids[TORCH_HUB_SOURCE] = url
        return ids

    def build_kwargs(self, image_size: int) -> dict[str, Any]:
        """timm build arguments for an encoder of this family.

        Args:
            image_size: the side of the images it will see (any size works: ``dynamic_img_size``).

        Returns:
            ``num_classes=0``, ``dynamic_img_size=True`` and ``img_size`` (``native_img_size`` when the family has
            one, else ``image_size``).
        """
        return {"num_classes": 0, "dynamic_img_size": True, "img_size": self.native_img_size or image_size}

    def format_help(self, model: str) -> str:
        """The sentence error messages end with: the family's formats and the weight sources to pass instead.

        Args:
            model: the timm model name the weights were for.

        Returns:
            The help sentence.
        """
        names = "; ".join(f"{f.name} ({f.where})" for f in self.formats)
        return (f"{self.title} weights must be in one of its published formats: {names}. Pass weights='hub' for "
                f"timm's download (timm/{model}), 'hf-hub:owner/name[@revision]' for a hub repo, "
                f"'{TORCH_HUB_SOURCE}' for Meta's release file where it has one, or a local file/directory")

    def detect(self, sd: StateDict) -> WeightsFormat | None:
        """The family's format a state dict is in, from its keys.

        Args:
            sd: the state dict read from a weights file.

        Returns:
            The first of ``formats`` whose ``detect`` accepts it; None: none does.
        """
        return next((f for f in self.formats if f.detect(sd)), None)


def _release_url(model: str) -> str | None:
    """Meta's release URL of a timm model (its pretrained config's ``url``), if timm knows one."""
    from timm.models import get_pretrained_cfg  # heavy (timm); only when hub ids are asked for

    try:
        cfg = get_pretrained_cfg(model)
    except Exception:  # an unknown tag: timm knows no release of it
        return None
    return (cfg.url or None) if cfg is not None else None


def valid_sizes(patch: int, near: int) -> list[int]:
    """Image sides that are multiples of a patch size, around a given side.

    Args:
        patch: the patch side.
        near: the side asked for.

    Returns:
        The multiples of ``patch`` just below and above ``near`` (never less than one patch; ``near`` itself left
        out unless it is the only one).

    Example:
        >>> valid_sizes(16, 100)
        [96, 112]
    """
    below = max(patch, near // patch * patch)
    return sorted({below, below + patch} - {near} or {below})


def check_image_size(family: EncoderFamily, model: str, image_size: int) -> None:
    """Check that the model's patches tile an image side exactly.

    Args:
        family: the model's family.
        model: the timm model name (its patch size is read from it).
        image_size: the image side to check.

    Raises:
        ValueError: ``image_size`` is smaller than one patch or not a multiple of the patch size (the message names
            valid sizes near it); or the name has no patch size.
    """
    patch = family.patch_size(model)
    if image_size < patch or image_size % patch:
        examples = ", ".join(str(patch * k) for k in (4, 8, 16))
        raise ValueError(f"image_size={image_size} is not a multiple of the patch size {patch} of {family.title} "
                         f"{model}: valid sizes near it are {valid_sizes(patch, image_size)} (e.g. {examples}); "
                         "collect, render and embed at one of them")


def resolve_source(source: str | Path, family: EncoderFamily, model: str) -> Path:
    """The local weights file a source names, downloading it first when it is on a hub.

    Args:
        source: a file, a directory holding one (``model.safetensors``/``pytorch_model.bin``, else the one
            ``*.safetensors`` or ``*.pth`` file), ``hf-hub:owner/name[@revision]`` (downloaded into the Hugging Face
            cache) or ``torch-hub`` (Meta's release file, :func:`torch_hub_file`).
        family: the encoder's family.
        model: the timm model name.

    Returns:
        The weights file.

    Raises:
        FileNotFoundError: the file does not exist, or the directory holds no single weights file.
    """
    repo = hub_repo(str(source))
    if repo is not None:
        path = Path(snapshot_download(repo[0], revision=repo[1],
                                      allow_patterns=["*.json", "*.safetensors", "*.bin", "*.pth"]))
    elif str(source) == TORCH_HUB_SOURCE:
        path = torch_hub_file(family, model)
    else:
        path = Path(source).expanduser()
    if path.is_dir():
        for name in WEIGHT_FILES:
            if (path / name).is_file():
                return path / name
        found = sorted(p.name for p in path.glob("*.safetensors")) + sorted(p.name for p in path.glob("*.pth"))
        if len(found) == 1:
            return path / found[0]
        raise FileNotFoundError(f"{path} holds no single weights file (looked for {list(WEIGHT_FILES)}, "
                                f"*.safetensors, *.pth; found {found}). {family.format_help(model)}")
    if not path.is_file():
        raise FileNotFoundError(f"encoder weights file {path} does not exist. {family.format_help(model)}")
    return path


def torch_hub_file(family: EncoderFamily, model: str) -> Path:
    """Meta's release file of a model in torch.hub's checkpoint folder, downloaded there when missing.

    Args:
        family: the model's family.
        model: the timm model name.

    Returns:
        ``$TORCH_HOME/hub/checkpoints/<file>``.

    Raises:
        WeightsFormatError: the model has no torch.hub release file.
        FileNotFoundError: the file is not cached and ``HF_HUB_OFFLINE`` is set.
    """
    url = family.hub_ids(model).get(TORCH_HUB_SOURCE)
    if url is None:
        raise WeightsFormatError(f"{family.title} {model} has no torch.hub release file; "
                                 f"{family.format_help(model)}")
    path = Path(torch.hub.get_dir()) / "checkpoints" / url.rsplit("/", 1)[-1]
    if not path.is_file():
        if os.environ.get("HF_HUB_OFFLINE", "0") not in ("0", "", "false", "False"):
            raise FileNotFoundError(f"{path} is not in torch.hub's cache and HF_HUB_OFFLINE is set: download {url} "
                                    f"there (or set $TORCH_HOME to where it is), or unset HF_HUB_OFFLINE")
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.hub.download_url_to_file(url, str(path))
    return path


def read_state_dict(path: Path, help_text: str) -> StateDict:
    """The tensors of a weights file, unwrapped from the usual containers.

    Args:
        path: a ``.safetensors`` file, or a torch file (read with ``weights_only=True``).
        help_text: the family's format help, appended to error messages.

    Returns:
        The state dict, taken out of a ``teacher``, ``model_ema``, ``model``, ``module`` or ``state_dict`` entry and
        without a DINO training checkpoint's ``backbone.`` prefix.

    Raises:
        WeightsFormatError: a torch file that is not tensors only (a pickle with code, or no torch file), or a file
            with no state dict of tensors.
    """
    if path.suffix == ".safetensors":
        sd: dict = load_file(str(path))
    else:
        try:
            sd = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # a pickle with code in it, or not a torch file at all
            raise WeightsFormatError(f"{path} is not a tensors-only torch checkpoint ({e}). {help_text}") from e
    for key in ("teacher", "model_ema", "model", "module", "state_dict"):
        if isinstance(sd.get(key), dict):
            sd = sd[key]
    if any(k.startswith("backbone.") for k in sd):  # a DINO training checkpoint's teacher
        sd = {k[len("backbone."):]: v for k, v in sd.items() if k.startswith("backbone.")}
    if not sd or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise WeightsFormatError(f"{path} holds no state dict of tensors. {help_text}")
    return sd


def load_into(family: EncoderFamily, model: torch.nn.Module, source: str | Path, name: str,
              others: tuple[EncoderFamily, ...] = ()) -> LoadReport:
    """Load a family's weights from a source in any of its formats into a timm model built with the same shape.

    Args:
        family: the encoder's family.
        model: the timm model; loaded strictly (every key consumed, or dropped on purpose by the format's
            conversion).
        source: the weights source (:func:`resolve_source`).
        name: the timm model name.
        others: the families whose weights to name when ``source`` is not this family's (a DINOv2 file given to a
            DINOv3 encoder is refused, naming the encoder it fits).

    Returns:
        The format, the file's name and the keys dropped.

    Raises:
        WeightsFormatError: the state dict is in none of the family's formats, or does not fit the model.
        FileNotFoundError: the source names no weights file.
    """
    path = resolve_source(source, family, name)
    sd = read_state_dict(path, family.format_help(name))
    fmt = family.detect(sd)
    if fmt is None:
        raise WeightsFormatError(_not_this_family(family, name, sd, path, others))
    dropped: list[str] = []
    if fmt.convert is not None:
        sd, dropped = fmt.convert(sd, model, path)
    try:
        model.load_state_dict(sd, strict=True)
    except RuntimeError as e:
        raise WeightsFormatError(f"{path} ({family.title}, {fmt.name} format) does not fit {type(model).__name__} "
                                 f"(embed_dim {getattr(model, 'embed_dim', '?')}, depth "
                                 f"{len(getattr(model, 'blocks', []))}): {str(e)[:600]}. Build the encoder with "
                                 "the checkpoint's architecture (name/model_kwargs)") from e
    return LoadReport(format=fmt.name, path=path.name, dropped=sorted(set(dropped)))


def _not_this_family(family: EncoderFamily, name: str, sd: StateDict, path: Path,
                     others: tuple[EncoderFamily, ...]) -> str:
    for other in others:
        fmt = other.detect(sd)
        if fmt is not None:
            return (f"{path} holds {other.title} weights ({fmt.name} format), but the encoder is {family.title} "
                    f"({name}): build it as {other.title} (--encoder {other.default_model}, or the name of the "
                    f"checkpoint's {other.title} model), or pass {family.title} weights")
    return f"unrecognised weights in {path} (first keys: {sorted(sd)[:6]}). {family.format_help(name)}"


def check_transformers_config(family: EncoderFamily, path: Path, want: dict[str, Any]) -> None:
    """Check that a transformers directory's ``config.json`` is the family's and describes the architecture built.

    Nothing is checked when the weights file has no ``config.json`` beside it.

    Args:
        family: the encoder's family (its ``transformers_model_type``).
        path: the weights file; its folder's ``config.json`` is read.
        want: config key -> the built model's value (None: not checked).

    Raises:
        WeightsFormatError: the config's ``model_type`` is another model's, or a key of ``want`` differs.
    """
    cfg_path = path.parent / "config.json"
    if not cfg_path.is_file():
        return
    cfg = json.loads(cfg_path.read_text())
    if cfg.get("model_type") not in (None, family.transformers_model_type):
        raise WeightsFormatError(f"{cfg_path} is a {cfg['model_type']!r} model, not "
                                 f"{family.transformers_model_type}: not {family.title} weights")
    bad = {k: (cfg[k], v) for k, v in want.items() if k in cfg and v is not None and cfg[k] != v}
    if bad:
        raise WeightsFormatError(f"{cfg_path} does not match the encoder built ({{key: (file, model)}}: {bad}); "
                                 "build the encoder with the checkpoint's architecture (name/model_kwargs)")


def zero_or_refuse(bias: torch.Tensor, key: str) -> None:
    """Check that a bias the architecture has no place for carries nothing, so it may be dropped.

    Args:
        bias: the bias tensor.
        key: its key in the state dict (for the message).

    Raises:
        WeightsFormatError: the bias is not all zero.
    """
    if bias.abs().max() > 0:
        raise WeightsFormatError(f"{key} is not zero, but the architecture has no q/v bias: build the encoder with "
                                 "model_kwargs={'qkv_bias': True}")


def move_block_keys(sd: StateDict, out: StateDict, src: str, dst: str, table: dict[str, str]) -> None:
    """Move one block's tensors from one state dict into another, renamed.

    Args:
        sd: the source state dict; the moved keys are removed from it.
        out: the state dict the tensors go into.
        src: the block's key prefix in ``sd``.
        dst: the block's key prefix in ``out``.
        table: source module name -> target module name: a module's ``.weight``/``.bias`` pair, or a single tensor
            where the name ends in ``lambda1`` (a layer scale). Names missing from ``sd`` are skipped.
    """
    for a, b in table.items():
        for suffix in (("",) if a.endswith("lambda1") else (".weight", ".bias")):
            if f"{src}{a}{suffix}" in sd:
                out[f"{dst}{b}{suffix}"] = sd.pop(f"{src}{a}{suffix}")


def strip_prefixes(sd: StateDict, prefixes: str) -> StateDict:
    """A state dict's keys without the leading wrappers a transformers checkpoint may carry.

    Args:
        sd: the state dict.
        prefixes: a regular expression of the prefixes (``^(model\\.)?(dinov2\\.)?``), removed with ``re.sub``.

    Returns:
        A new dict, same tensors.
    """
    return {re.sub(prefixes, "", k): v for k, v in sd.items()}

"""DINOv2 (``vit_*_patch14_dinov2``): weights in every published format, converted to timm's ``VisionTransformer``.

Formats (detected from the keys, never from the file name):

* ``timm``: timm's own names (``pos_embed``, ``blocks.N.attn.qkv.weight``, ``blocks.N.ls1.gamma``), e.g. the hub's
  ``timm/vit_small_patch14_dinov2.lvd142m`` ``model.safetensors``;
* ``torch-hub``: Meta's release for ``torch.hub.load("facebookresearch/dinov2", "dinov2_vits14")``
  (``dinov2_vits14_pretrain.pth``: timm's names plus ``mask_token``), converted by **timm's own** checkpoint filter
  (``timm.models.vision_transformer.checkpoint_filter_fn``), so the mapping is not ours;
* ``transformers``: Hugging Face's ``Dinov2Model`` (``facebook/dinov2-small``, or any ``save_pretrained``
  directory), under either attention naming: the releases' ``attention.attention.{query,key,value}`` /
  ``attention.output.dense`` (what transformers 5.27 still writes) or 5.27's in-memory ``attention.{q,k,v,o}_proj``;
  converted here: q/k/v fused into timm's ``qkv``.

Keys knowingly dropped: ``mask_token`` (Meta's and transformers'; pretraining only). Every other key must be
consumed: the load is strict.

Position embeddings: every checkpoint holds them at the 37x37 grid of 518 px (+1 for the class token). The encoder
is built at that grid (:attr:`~.EncoderFamily.native_img_size`) and interpolates them to the image's grid at
each forward pass, as ``Dinov2Model`` and Meta's model do, so the loaded weights (and the fingerprint) are the
published ones at every image size. The interpolation is timm's (bicubic, antialiased); transformers' is bicubic
without antialiasing and Meta's adds a 0.1 offset to the scale, so at sizes other than 518 px the three give
slightly different position embeddings (tests/model/test_dinov2_weights.py measures it).

Surrogate rules (recipe v1, :data:`SURROGATE_RECIPE`, following timm's ``VisionTransformer`` init):
``pos_embed`` std 0.02, ``cls_token``/``reg_token`` std 1e-6, layer scales ``blocks.N.ls1/ls2.gamma`` their
``init_values``; the rest are the shared rules of :mod:`..surrogate` (no depth scaling: timm's ViT has none).
"""

from __future__ import annotations

import re
from pathlib import Path

import torch

from rewarding_dino_gym.model.families.base import (
    TORCH_HUB_SOURCE,
    EncoderFamily,
    Rule,
    StateDict,
    WeightsFormat,
    WeightsFormatError,
    check_transformers_config,
    move_block_keys,
    strip_prefixes,
)
from rewarding_dino_gym.model.surrogate import LINEAR_STD, owner, uniform_bound_for_std

SURROGATE_RECIPE = 1
"""Version of the DINOv2 surrogate recipe: 1 = the portable integer-RNG recipe with this module's rules."""
NATIVE_IMG_SIZE = 518  # the published checkpoints' grid: 37 x 14 px
_TOKEN_STD = 1e-6  # timm's (and Meta's) init of the class and register tokens

# transformers Dinov2Layer -> timm Block, per weight/bias pair or single tensor
_HF_BLOCK = {"norm1": "norm1", "norm2": "norm2", "attention.o_proj": "attn.proj", "mlp.fc1": "mlp.fc1",
             "mlp.fc2": "mlp.fc2", "layer_scale1.lambda1": "ls1.gamma", "layer_scale2.lambda1": "ls2.gamma"}
# the release's attention names -> transformers 5.27's (the renames its from_pretrained applies)
_HF_OLD_NAMES = {"attention.attention.query": "attention.q_proj", "attention.attention.key": "attention.k_proj",
                 "attention.attention.value": "attention.v_proj", "attention.output.dense": "attention.o_proj"}


def _new_attention_names(sd: StateDict) -> StateDict:
    out = {}
    for k, v in sd.items():
        for old, new in _HF_OLD_NAMES.items():
            k = k.replace(f".{old}.", f".{new}.")
        out[k] = v
    return out


def from_transformers(sd: StateDict, model: torch.nn.Module, path: Path | None = None) -> tuple[StateDict, list[str]]:
    """transformers ``Dinov2Model`` keys (either attention naming) -> timm ``VisionTransformer`` keys.

    Args:
        sd: the checkpoint's state dict (consumed: converted keys are popped from it).
        model: the timm model the keys are for.
        path: the weights file; its folder's ``config.json``, when there is one, must describe ``model``.

    Returns:
        The timm state dict, and the keys dropped on purpose (``embeddings.mask_token``).

    Raises:
        WeightsFormatError: a SwiGLU MLP (ViT-g/14), a block with only some of its q/k/v tensors, keys the
            architecture has no place for, or a ``config.json`` of another model.
    """
    if path is not None:
        _check_transformers_config(path, model)
    sd = _new_attention_names(strip_prefixes(sd, r"^(model\.)?(dinov2\.)?"))
    if any(".mlp.weights_in." in k or ".mlp.gate_proj." in k for k in sd):
        raise WeightsFormatError("this Dinov2Model has a SwiGLU MLP (use_swiglu_ffn=True, ViT-g/14): not supported; "
                                 "use ViT-S/14, B/14 or L/14 weights")
    out = {"cls_token": sd.pop("embeddings.cls_token"), "pos_embed": sd.pop("embeddings.position_embeddings"),
           "patch_embed.proj.weight": sd.pop("embeddings.patch_embeddings.projection.weight"),
           "patch_embed.proj.bias": sd.pop("embeddings.patch_embeddings.projection.bias"),
           "norm.weight": sd.pop("layernorm.weight"), "norm.bias": sd.pop("layernorm.bias")}
    dropped = ["embeddings.mask_token"] if sd.pop("embeddings.mask_token", None) is not None else []
    blocks = sorted({int(m.group(1)) for k in sd if (m := re.match(r"encoder\.layer\.(\d+)\.", k))})
    for i in blocks:
        src, dst = f"encoder.layer.{i}.", f"blocks.{i}."
        for suffix in ("weight", "bias"):
            parts = [sd.pop(f"{src}attention.{n}_proj.{suffix}", None) for n in "qkv"]
            if all(p is not None for p in parts):
                out[f"{dst}attn.qkv.{suffix}"] = torch.cat(parts, 0)
            elif any(p is not None for p in parts):
                raise WeightsFormatError(f"{src}attention has some of the q/k/v {suffix}es only; not a Dinov2Model")
        move_block_keys(sd, out, src, dst, _HF_BLOCK)
    if sd:
        raise WeightsFormatError(f"transformers keys this architecture has no place for: {sorted(sd)[:8]} "
                                 "(another variant?). " + FAMILY.format_help(FAMILY.default_model))
    return out, dropped


def from_torch_hub(sd: StateDict, model: torch.nn.Module, path: Path | None = None) -> tuple[StateDict, list[str]]:
    """Meta's torch.hub keys -> timm's, by timm's own ``checkpoint_filter_fn`` (which drops ``mask_token``).

    Args:
        sd: the release file's state dict.
        model: the timm model the keys are for (the filter resamples the position embeddings to its grid).
        path: the weights file (unused: the format's converters share one signature).

    Returns:
        The timm state dict, and the keys dropped on purpose (``mask_token``).
    """
    from timm.models.vision_transformer import checkpoint_filter_fn  # heavy (timm); only when converting

    dropped = [k for k in sd if k == "mask_token"]
    return checkpoint_filter_fn(dict(sd), model), dropped


def _check_transformers_config(path: Path, model: torch.nn.Module) -> None:
    grid = model.patch_embed.grid_size
    patch = int(model.patch_embed.patch_size[0])
    check_transformers_config(FAMILY, path, {
        "hidden_size": getattr(model, "embed_dim", None), "num_hidden_layers": len(getattr(model, "blocks", [])),
        "num_attention_heads": model.blocks[0].attn.num_heads if len(model.blocks) else None,
        "patch_size": patch, "image_size": grid[0] * patch if grid[0] == grid[1] else None,
        "use_swiglu_ffn": False})


def _timm_keys(sd: StateDict) -> bool:
    return "pos_embed" in sd and "blocks.0.attn.qkv.weight" in sd and "blocks.0.ls1.gamma" in sd \
        and "mask_token" not in sd


FORMATS = (
    WeightsFormat(TORCH_HUB_SOURCE, "Meta's dinov2_vits14_pretrain.pth: timm's names and mask_token",
                  lambda sd: "mask_token" in sd and "pos_embed" in sd and "blocks.0.attn.qkv.weight" in sd,
                  from_torch_hub),
    WeightsFormat("transformers", "transformers' Dinov2Model, e.g. facebook/dinov2-small",
                  lambda sd: any(k.endswith("embeddings.patch_embeddings.projection.weight") for k in sd),
                  from_transformers),
    WeightsFormat("timm", "timm's own, e.g. timm/vit_small_patch14_dinov2.lvd142m", _timm_keys),
)


def surrogate_rule(model: torch.nn.Module, name: str, param: torch.Tensor) -> Rule | None:
    """DINOv2's own surrogate rules (timm's ViT init): position embedding, class/register tokens, LayerScale gammas.

    Args:
        model: the timm model being initialised.
        name: the parameter's state-dict name.
        param: the parameter.

    Returns:
        The parameter's :data:`~.base.Rule`; None: the shared rules of :mod:`..surrogate` decide.
    """
    module, module_name, leaf = owner(model, name)
    if not module_name and leaf == "pos_embed":
        return "uniform", uniform_bound_for_std(LINEAR_STD)
    if not module_name and leaf in ("cls_token", "reg_token"):
        return "uniform", uniform_bound_for_std(_TOKEN_STD)
    if leaf == "gamma" and getattr(module, "init_values", None) is not None:  # timm's LayerScale (ls1, ls2)
        return "constant", float(module.init_values)
    return None


FAMILY = EncoderFamily(
    name="dinov2", title="DINOv2", default_model="vit_small_patch14_dinov2.lvd142m",
    model_pattern=r"vit_\w+_patch14_(reg4_)?dinov2", formats=FORMATS, surrogate_rule=surrogate_rule,
    surrogate_recipe=SURROGATE_RECIPE, surrogate_stream=f"rdino-surrogate/dinov2/v{SURROGATE_RECIPE}",
    weights_env_var="RDINO_DINOV2_WEIGHTS", transformers_model_type="dinov2",
    transformers_repos={"vit_small_patch14_dinov2.lvd142m": "facebook/dinov2-small",
                        "vit_base_patch14_dinov2.lvd142m": "facebook/dinov2-base",
                        "vit_large_patch14_dinov2.lvd142m": "facebook/dinov2-large"},
    native_img_size=NATIVE_IMG_SIZE,
)

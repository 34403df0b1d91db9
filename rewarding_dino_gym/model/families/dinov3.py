"""DINOv3 (``vit_*_patch16_dinov3*``): weights in every published format, converted to timm's ``Eva``.

Formats (detected from the keys, never from the file name):

* ``timm``: timm's own names (``reg_token``, ``blocks.N.attn.qkv.weight``, ``gamma_1``), e.g. the hub's
  ``timm/vit_small_patch16_dinov3.lvd1689m`` ``model.safetensors``;
* ``meta``: Meta's original checkpoint (``dinov3_vits16_pretrain_lvd1689m-08c60483.pth``: ``storage_tokens``,
  ``ls1.gamma``, ``qkv.bias_mask``, ``rope_embed.periods``), converted by **timm's own** checkpoint filter
  (``timm.models.eva.checkpoint_filter_fn``), so the mapping is not ours;
* ``transformers``: Hugging Face's ``DINOv3ViTModel`` (``facebook/dinov3-vits16-pretrain-lvd1689m``, or any
  ``save_pretrained`` directory: ``embeddings.register_tokens``, ``layer.N.attention.q_proj``,
  ``layer_scale1.lambda1``), converted here: q/k/v projections fused into timm's ``qkv``.

Keys knowingly dropped: Meta's ``mask_token``, ``*.bias_mask``, ``rope_embed.periods`` (RoPE is recomputed) and
transformers' ``embeddings.mask_token`` (pretraining only); q/v biases only where they are all zero and the target
architecture has none (timm builds ViT-S/16 with ``qkv_bias=False``: the released biases are zero). Every other
key must be consumed: the load is strict.

Surrogate rules (recipe v2, :data:`SURROGATE_RECIPE`; v1 was timm's init under ``torch.manual_seed``, CPU-dependent
and withdrawn): ``cls_token``/``reg_token`` std 0.02, layer scales ``gamma_1/gamma_2`` the block's ``init_values``,
q/v biases 0, and the attention output and MLP ``fc2`` weights of block ``i`` at std ``0.02 / sqrt(2 (i + 1))``
(timm's ``fix_init_weight`` for Eva); the rest are the shared rules of :mod:`..surrogate`.

This module is also 0.2's ``rewarding_dino_gym.model.dinov3_formats`` (a deprecated alias of it): its names stay.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import torch

import rewarding_dino_gym.model.families.base as _base
from rewarding_dino_gym.hub.repo_ids import HUB_PREFIX, hub_repo  # noqa: F401  (re-exported, as 0.2's module did)
from rewarding_dino_gym.model.families.base import (  # noqa: F401  (WEIGHT_FILES, LoadReport: 0.2's module had them)
    WEIGHT_FILES,
    EncoderFamily,
    LoadReport,
    Rule,
    StateDict,
    WeightsFormat,
    WeightsFormatError,
    zero_or_refuse,
)
from rewarding_dino_gym.model.surrogate import LINEAR_STD, block_index, owner, uniform_bound_for_std

SURROGATE_RECIPE = 2
"""Version of the DINOv3 surrogate recipe: 1 = ``timm.create_model`` under ``torch.manual_seed`` (CPU-dependent,
withdrawn); 2 = the portable integer-RNG recipe (:mod:`..surrogate`) with this module's rules."""

_HF_BLOCK = {"norm1": "norm1", "norm2": "norm2", "attention.o_proj": "attn.proj", "mlp.up_proj": "mlp.fc1",
             "mlp.down_proj": "mlp.fc2", "layer_scale1.lambda1": "gamma_1", "layer_scale2.lambda1": "gamma_2"}
#: Meta keys timm's filter skips on purpose (pretraining only, recomputed, or training-only norms/projectors).
META_DROPPED = (r"mask_token$", r"\.bias_mask$", r"^rope_embed\.", r"^projectors\.", r"^local_cls_norm")


def _has_qv_bias(model: torch.nn.Module) -> bool:
    return any(n.endswith("attn.q_bias") for n, _ in model.named_parameters())


def from_transformers(sd: StateDict, model: torch.nn.Module, path: Path | None = None) -> tuple[StateDict, list[str]]:
    """transformers ``DINOv3ViTModel`` keys -> timm ``Eva`` keys (``model.`` prefix of transformers >= 5 or not).

    Args:
        sd: the checkpoint's state dict (consumed: converted keys are popped from it).
        model: the timm model the keys are for (whether it has q/v biases decides where the released ones go).
        path: the weights file; its folder's ``config.json``, when there is one, must describe ``model``.

    Returns:
        The timm state dict, and the keys dropped on purpose (``embeddings.mask_token``, zero q/v biases the model
        has no place for).

    Raises:
        WeightsFormatError: a key bias, keys the architecture has no place for (a gated MLP), non-zero q/v biases
            for a model without them, or a ``config.json`` of another model.
    """
    if path is not None:
        _check_transformers_config(path, model)
    sd = _base.strip_prefixes(sd, r"^(model\.)?(dinov3\.)?")
    has_qv_bias = _has_qv_bias(model)
    out = {"cls_token": sd.pop("embeddings.cls_token"), "patch_embed.proj.weight":
           sd.pop("embeddings.patch_embeddings.weight"), "patch_embed.proj.bias":
           sd.pop("embeddings.patch_embeddings.bias"), "norm.weight": sd.pop("norm.weight"),
           "norm.bias": sd.pop("norm.bias")}
    regs = sd.pop("embeddings.register_tokens", None)
    if regs is not None and regs.shape[1]:
        out["reg_token"] = regs
    dropped = ["embeddings.mask_token"] if sd.pop("embeddings.mask_token", None) is not None else []
    blocks = sorted({int(m.group(1)) for k in sd if (m := re.match(r"layer\.(\d+)\.", k))})
    for i in blocks:
        src, dst = f"layer.{i}.", f"blocks.{i}."
        q, k, v = (sd.pop(f"{src}attention.{n}_proj.weight") for n in "qkv")
        out[f"{dst}attn.qkv.weight"] = torch.cat([q, k, v], 0)
        for n in "qv":
            b = sd.pop(f"{src}attention.{n}_proj.bias", None)
            if b is None:
                continue
            if has_qv_bias:
                out[f"{dst}attn.{n}_bias"] = b
            else:
                zero_or_refuse(b, f"{src}attention.{n}_proj.bias")
                dropped.append(f"{src}attention.{n}_proj.bias")
        if sd.pop(f"{src}attention.k_proj.bias", None) is not None:
            raise WeightsFormatError("this DINOv3ViTModel has a key bias (key_bias=True); DINOv3 has none")
        _base.move_block_keys(sd, out, src, dst, _HF_BLOCK)
    if sd:
        raise WeightsFormatError(f"transformers keys this architecture has no place for: {sorted(sd)[:8]} "
                                 "(a gated MLP or another variant?). " + FORMAT_HELP)
    return out, dropped


def from_meta(sd: StateDict, model: torch.nn.Module, path: Path | None = None) -> tuple[StateDict, list[str]]:
    """Meta's keys -> timm's, by timm's own ``checkpoint_filter_fn``; what it skips is listed as dropped.

    Args:
        sd: Meta's checkpoint's state dict.
        model: the timm model the keys are for.
        path: the weights file (unused: the format's converters share one signature).

    Returns:
        The timm state dict, and the keys dropped on purpose (:data:`META_DROPPED`, and the q/v biases when the
        model has none).

    Raises:
        WeightsFormatError: the model has no q/v biases and the checkpoint's (masked) biases are not zero.
    """
    from timm.models.eva import checkpoint_filter_fn  # heavy (timm); only when Meta's .pth is converted

    dropped = [k for k in sd if any(re.search(p, k) for p in META_DROPPED)]
    if not _has_qv_bias(model):  # timm skips the biases then: make sure they carry nothing
        for k in [k for k in sd if k.endswith("attn.qkv.bias")]:
            zero_or_refuse(sd[k] * sd.get(k + "_mask", torch.ones_like(sd[k])), k)
            dropped.append(k)
        sd = {k: v for k, v in sd.items() if not k.endswith("attn.qkv.bias")}
    return checkpoint_filter_fn(dict(sd), model), dropped


def _check_transformers_config(path: Path, model: torch.nn.Module) -> None:
    _base.check_transformers_config(FAMILY, path, {
        "hidden_size": getattr(model, "embed_dim", None), "num_hidden_layers": len(getattr(model, "blocks", [])),
        "num_register_tokens": getattr(model, "num_reg_tokens", None),
        "patch_size": int(model.patch_embed.patch_size[0]), "use_gated_mlp": False})


def _timm_keys(sd: StateDict) -> bool:
    # Eva: no absolute position embedding (RoPE), layer scales as gamma_1 (a DINOv2 ViT has pos_embed, ls1.gamma)
    return "patch_embed.proj.weight" in sd and "blocks.0.attn.qkv.weight" in sd and "pos_embed" not in sd \
        and "storage_tokens" not in sd


FORMATS = (
    WeightsFormat("meta", "Meta's original .pth: storage_tokens, ls1.gamma",
                  lambda sd: "storage_tokens" in sd and "blocks.0.attn.qkv.weight" in sd, from_meta),
    WeightsFormat("transformers", "transformers' DINOv3ViTModel, e.g. facebook/dinov3-vits16-pretrain-lvd1689m",
                  lambda sd: any(k.endswith("embeddings.patch_embeddings.weight") for k in sd), from_transformers),
    WeightsFormat("timm", "timm's own, e.g. timm/vit_small_patch16_dinov3.lvd1689m", _timm_keys),
)


def surrogate_rule(model: torch.nn.Module, name: str, param: torch.Tensor) -> Rule | None:
    """DINOv3's own surrogate rules (Eva): tokens, layer scales, q/v biases, depth-scaled output projections.

    Args:
        model: the timm model being initialised.
        name: the parameter's state-dict name.
        param: the parameter.

    Returns:
        The parameter's :data:`~.base.Rule`; None: the shared rules of :mod:`..surrogate` decide.
    """
    module, module_name, leaf = owner(model, name)
    if isinstance(module, torch.nn.Linear) and leaf == "weight":
        block = block_index(name)
        if block is not None and (name.endswith("attn.proj.weight") or name.endswith("mlp.fc2.weight")):
            return "uniform", uniform_bound_for_std(LINEAR_STD / math.sqrt(2.0 * (block + 1)))
        return None
    if leaf in ("cls_token", "reg_token", "pos_embed") and not module_name:
        return "uniform", uniform_bound_for_std(LINEAR_STD)
    if leaf in ("gamma_1", "gamma_2") and getattr(module, "init_values", None) is not None:
        return "constant", float(module.init_values)
    if leaf in ("q_bias", "k_bias", "v_bias"):
        return "constant", 0.0
    return None


FAMILY = EncoderFamily(
    name="dinov3", title="DINOv3", default_model="vit_small_patch16_dinov3.lvd1689m",
    model_pattern=r"vit_\w+_patch16_dinov3(_qkvb)?", formats=FORMATS, surrogate_rule=surrogate_rule,
    surrogate_recipe=SURROGATE_RECIPE, surrogate_stream=f"rdino-surrogate/v{SURROGATE_RECIPE}",
    weights_env_var="RDINO_DINOV3_WEIGHTS", transformers_model_type="dinov3_vit",
    transformers_repos={"vit_small_patch16_dinov3.lvd1689m": "facebook/dinov3-vits16-pretrain-lvd1689m"},
    withdrawn_recipes={1: "recipe v1 (torch-seeded init) gave other weights on other CPUs and is withdrawn"},
)
FORMAT_HELP = FAMILY.format_help(FAMILY.default_model)


# 0.2's module functions, kept with their signatures (the family's default model names the hub ids in messages)
def resolve_source(source: str | Path) -> Path:
    """A local weights file for a source (0.2's signature of :func:`.base.resolve_source`, for DINOv3).

    Args:
        source: a file, a directory holding one, ``hf-hub:owner/name[@revision]`` or ``torch-hub``.

    Returns:
        The weights file.
    """
    return _base.resolve_source(source, FAMILY, FAMILY.default_model)


def read_state_dict(path: Path) -> StateDict:
    """The tensors of a weights file (0.2's signature of :func:`.base.read_state_dict`).

    Args:
        path: a ``.safetensors`` or tensors-only torch file.

    Returns:
        The state dict, unwrapped from its container.
    """
    return _base.read_state_dict(path, FORMAT_HELP)


def detect_format(sd: StateDict) -> str:
    """The DINOv3 format of a state dict.

    Args:
        sd: a state dict.

    Returns:
        ``timm``, ``meta`` or ``transformers``.

    Raises:
        WeightsFormatError: it is in none of them (the message names them).
    """
    fmt = FAMILY.detect(sd)
    if fmt is None:
        raise WeightsFormatError(f"unrecognised weights (first keys: {sorted(sd)[:6]}). {FORMAT_HELP}")
    return fmt.name


def load_into(model: torch.nn.Module, source: str | Path) -> LoadReport:
    """Load DINOv3 weights (any format above) into a timm ``Eva`` built with the same shape (0.2's signature of
    :func:`.base.load_into`).

    Args:
        model: the timm model.
        source: the weights source (:func:`resolve_source`).

    Returns:
        The format, the file's name and the keys dropped.
    """
    return _base.load_into(FAMILY, model, source, FAMILY.default_model)

"""DINOv3 weights in every published format, converted to one architecture: timm's ``Eva`` (``vit_*_dinov3``).

Formats (detected from the keys, never from the file name):

* ``timm``: timm's own names (``reg_token``, ``blocks.N.attn.qkv.weight``, ``gamma_1``), e.g. the hub's
  ``timm/vit_small_patch16_dinov3.lvd1689m`` ``model.safetensors``;
* ``meta``: Meta's original checkpoint (``dinov3_vits16_pretrain_lvd1689m-08c60483.pth``: ``storage_tokens``,
  ``ls1.gamma``, ``qkv.bias_mask``, ``rope_embed.periods``), converted by **timm's own** checkpoint filter
  (``timm.models.eva.checkpoint_filter_fn``), so the mapping is not ours;
* ``transformers``: Hugging Face's ``DINOv3ViTModel`` (``facebook/dinov3-vits16-pretrain-lvd1689m``, or any
  ``save_pretrained`` directory: ``embeddings.register_tokens``, ``layer.N.attention.q_proj``,
  ``layer_scale1.lambda1``), converted here: q/k/v projections fused into timm's ``qkv``.

Sources: a ``.safetensors`` file, a ``.pth``/``.pt``/``.bin`` file (read with ``torch.load(weights_only=True)``:
tensors only, never arbitrary pickled objects), a directory holding one (a ``save_pretrained`` directory or a
hub snapshot), or a hub repo id ``hf-hub:owner/name[@revision]`` downloaded through ``huggingface_hub`` into its
cache (``$HF_TOKEN``, ``HF_HUB_OFFLINE`` and revision pinning honoured).

Keys knowingly dropped: Meta's ``mask_token``, ``*.bias_mask``, ``rope_embed.periods`` (RoPE is recomputed) and
transformers' ``embeddings.mask_token`` (pretraining only); q/v biases only where they are all zero and the target
architecture has none (timm builds ViT-S/16 with ``qkv_bias=False``: the released biases are zero). Every other
key must be consumed: :func:`load_into` loads strictly.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import torch
from huggingface_hub import snapshot_download
from safetensors.torch import load_file

from rewarding_dino_gym.hub.repo_ids import HUB_PREFIX, hub_repo  # noqa: F401  (re-exported)

WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")
FORMAT_HELP = ("DINOv3 weights must be timm's format (timm/vit_small_patch16_dinov3.lvd1689m), Meta's original "
               ".pth (storage_tokens, ls1.gamma), or transformers' DINOv3ViTModel (save_pretrained directory or "
               "hub repo, e.g. facebook/dinov3-vits16-pretrain-lvd1689m); pass weights='hub' for timm's "
               "download, 'hf-hub:owner/name[@revision]' for a hub repo, or a local file/directory")


class WeightsFormatError(ValueError):
    """A weights source in none of the DINOv3 formats, or one that does not fit the architecture."""


@dataclass
class LoadReport:
    """What a load did: the source's format, where its file was, the keys dropped on purpose."""

    format: str
    path: str
    dropped: list[str] = field(default_factory=list)


def resolve_source(source: str | Path) -> Path:
    """A local weights file for ``source``: a file, a directory holding one, or a hub repo (downloaded)."""
    repo = hub_repo(str(source))
    if repo is not None:
        path = Path(snapshot_download(repo[0], revision=repo[1],
                                      allow_patterns=["*.json", "*.safetensors", "*.bin", "*.pth"]))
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
                                f"*.safetensors, *.pth; found {found}). {FORMAT_HELP}")
    if not path.is_file():
        raise FileNotFoundError(f"encoder weights file {path} does not exist. {FORMAT_HELP}")
    return path


def read_state_dict(path: Path) -> dict[str, torch.Tensor]:
    """Tensors of a weights file, unwrapped from the usual containers (``model``, ``state_dict``, ``teacher``)."""
    if path.suffix == ".safetensors":
        sd: dict = load_file(str(path))
    else:
        try:
            sd = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # a pickle with code in it, or not a torch file at all
            raise WeightsFormatError(f"{path} is not a tensors-only torch checkpoint ({e}). {FORMAT_HELP}") from e
    for key in ("teacher", "model_ema", "model", "module", "state_dict"):
        if isinstance(sd.get(key), dict):
            sd = sd[key]
    if any(k.startswith("backbone.") for k in sd):  # a DINOv3 training checkpoint's teacher
        sd = {k[len("backbone."):]: v for k, v in sd.items() if k.startswith("backbone.")}
    if not sd or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise WeightsFormatError(f"{path} holds no state dict of tensors. {FORMAT_HELP}")
    return sd


def detect_format(sd: dict[str, torch.Tensor]) -> str:
    if "storage_tokens" in sd and "blocks.0.attn.qkv.weight" in sd:
        return "meta"
    if any(k.endswith("embeddings.patch_embeddings.weight") for k in sd):
        return "transformers"
    if "patch_embed.proj.weight" in sd and "blocks.0.attn.qkv.weight" in sd:
        return "timm"
    raise WeightsFormatError(f"unrecognised weights (first keys: {sorted(sd)[:6]}). {FORMAT_HELP}")


_HF_BLOCK = {"norm1": "norm1", "norm2": "norm2", "attention.o_proj": "attn.proj", "mlp.up_proj": "mlp.fc1",
             "mlp.down_proj": "mlp.fc2", "layer_scale1.lambda1": "gamma_1", "layer_scale2.lambda1": "gamma_2"}


def _zero_or_refuse(bias: torch.Tensor, key: str) -> None:
    if bias.abs().max() > 0:
        raise WeightsFormatError(f"{key} is not zero, but the architecture has no q/v bias: build the encoder with "
                                 "model_kwargs={'qkv_bias': True}")


def from_transformers(sd: dict[str, torch.Tensor], model: torch.nn.Module) -> tuple[dict, list[str]]:
    """transformers ``DINOv3ViTModel`` keys -> timm ``Eva`` keys (``model.`` prefix of transformers >= 5 or not)."""
    sd = {re.sub(r"^(model\.)?(dinov3\.)?", "", k): v for k, v in sd.items()}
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
                _zero_or_refuse(b, f"{src}attention.{n}_proj.bias")
                dropped.append(f"{src}attention.{n}_proj.bias")
        if sd.pop(f"{src}attention.k_proj.bias", None) is not None:
            raise WeightsFormatError("this DINOv3ViTModel has a key bias (key_bias=True); DINOv3 has none")
        for a, b in _HF_BLOCK.items():
            for suffix in (("",) if a.endswith("lambda1") else (".weight", ".bias")):
                if f"{src}{a}{suffix}" in sd:
                    out[f"{dst}{b}{suffix}"] = sd.pop(f"{src}{a}{suffix}")
    if sd:
        raise WeightsFormatError(f"transformers keys this architecture has no place for: {sorted(sd)[:8]} "
                                 "(a gated MLP or another variant?). " + FORMAT_HELP)
    return out, dropped


#: Meta keys timm's filter skips on purpose (pretraining only, recomputed, or training-only norms/projectors).
META_DROPPED = (r"mask_token$", r"\.bias_mask$", r"^rope_embed\.", r"^projectors\.", r"^local_cls_norm")


def _has_qv_bias(model: torch.nn.Module) -> bool:
    return any(n.endswith("attn.q_bias") for n, _ in model.named_parameters())


def from_meta(sd: dict[str, torch.Tensor], model: torch.nn.Module) -> tuple[dict, list[str]]:
    """Meta's keys -> timm's, by timm's own ``checkpoint_filter_fn``; what it skips is listed as dropped."""
    from timm.models.eva import checkpoint_filter_fn  # heavy (timm); only when Meta's .pth is converted

    dropped = [k for k in sd if any(re.search(p, k) for p in META_DROPPED)]
    if not _has_qv_bias(model):  # timm skips the biases then: make sure they carry nothing
        for k in [k for k in sd if k.endswith("attn.qkv.bias")]:
            _zero_or_refuse(sd[k] * sd.get(k + "_mask", torch.ones_like(sd[k])), k)
            dropped.append(k)
        sd = {k: v for k, v in sd.items() if not k.endswith("attn.qkv.bias")}
    return checkpoint_filter_fn(dict(sd), model), dropped


def load_into(model: torch.nn.Module, source: str | Path) -> LoadReport:
    """Load DINOv3 weights from ``source`` (any format above) into a timm ``Eva`` built with the same shape."""
    path = resolve_source(source)
    sd = read_state_dict(path)
    fmt = detect_format(sd)
    dropped: list[str] = []
    if fmt == "meta":
        sd, dropped = from_meta(sd, model)
    elif fmt == "transformers":
        _check_transformers_config(path, model)
        sd, dropped = from_transformers(sd, model)
    try:
        model.load_state_dict(sd, strict=True)
    except RuntimeError as e:
        raise WeightsFormatError(f"{path} ({fmt} format) does not fit {type(model).__name__} "
                                 f"(embed_dim {getattr(model, 'embed_dim', '?')}, depth "
                                 f"{len(getattr(model, 'blocks', []))}): {str(e)[:600]}. Build the encoder with "
                                 "the checkpoint's architecture (name/model_kwargs)") from e
    return LoadReport(format=fmt, path=path.name, dropped=sorted(set(dropped)))


def _check_transformers_config(path: Path, model: torch.nn.Module) -> None:
    """A transformers directory's config.json must describe the architecture built (else: a clear error)."""
    cfg_path = path.parent / "config.json"
    if not cfg_path.is_file():
        return
    cfg = json.loads(cfg_path.read_text())
    if cfg.get("model_type") not in (None, "dinov3_vit"):
        raise WeightsFormatError(f"{cfg_path} is a {cfg['model_type']!r} model, not dinov3_vit. {FORMAT_HELP}")
    want = {"hidden_size": getattr(model, "embed_dim", None), "num_hidden_layers": len(getattr(model, "blocks", [])),
            "num_register_tokens": getattr(model, "num_reg_tokens", None),
            "patch_size": int(model.patch_embed.patch_size[0])}
    bad = {k: (cfg[k], v) for k, v in want.items() if k in cfg and v is not None and cfg[k] != v}
    if cfg.get("use_gated_mlp"):
        bad["use_gated_mlp"] = (True, False)
    if bad:
        raise WeightsFormatError(f"{cfg_path} does not match the encoder built ({{key: (file, model)}}: {bad}); "
                                 "build the encoder with the checkpoint's architecture (name/model_kwargs)")

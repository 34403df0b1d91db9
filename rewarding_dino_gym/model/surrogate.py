"""The seeded surrogate encoder's weights, bit-identical on every machine.

Pretrained DINOv3 weights cannot be had everywhere, so the library can stand in a random-init model of the same
architecture. Heads are bound to their encoder by a fingerprint of its exact weights, so those weights must be
the same bytes on every CPU, thread count and OS. torch's random ops are not: under one seed,
``uniform_``/``trunc_normal_``/``erfinv_`` give other last bits per ``ATEN_CPU_CAPABILITY`` (default, avx2,
avx512). So no torch (and no libm or vectorised transcendental) function is on the path.

Recipe version 2 (:data:`SURROGATE_RECIPE`), per entry of the model's ``state_dict``:

* a stream of raw 64-bit draws from numpy's PCG64, seeded with the first 128 bits of
  ``sha256("rdino-surrogate/v2/<seed>/<parameter name>")``. Raw bit-generator output is stable across platforms and
  numpy versions (NEP 19); ``Generator`` float methods are not promised to be;
* the top 24 bits ``k`` of each draw give ``u = (k + 0.5) / 2**24`` exactly, and the value is
  ``(2u - 1) * bound`` computed in float64 (basic IEEE arithmetic, correctly rounded everywhere), then
  rounded to float32. ``bound`` is a Python float built with ``math.sqrt`` (correctly rounded, IEEE 754);
* the scales follow timm's own Eva/DINOv3 init, with a uniform of the same std in place of the truncated normal:
  Linear weights std 0.02, the attention output and MLP ``fc2`` weights of block ``i`` divided by
  ``sqrt(2 (i + 1))`` (timm's ``fix_init_weight``), Linear and q/v biases 0; the patch-embedding convolution's
  weight and bias uniform in ``±1/sqrt(fan_in)`` (PyTorch's Conv default); ``cls_token``/``reg_token``/
  ``pos_embed`` std 0.02; LayerNorm weight 1, bias 0; layer-scale ``gamma_1/gamma_2`` the block's ``init_values``.

A parameter the recipe does not know raises :class:`SurrogateRecipeError` rather than being left to torch, so a
timm change that adds one cannot silently make the weights CPU-dependent again.
"""

from __future__ import annotations

import hashlib
import math
import re

import numpy as np
import torch

SURROGATE_RECIPE = 2
"""Version of the surrogate weight recipe. 1 = ``timm.create_model`` under ``torch.manual_seed`` (CPU-dependent,
withdrawn); 2 = the portable integer-RNG recipe of this module."""

_LINEAR_STD = 0.02
_TOKEN_NAMES = ("cls_token", "reg_token", "pos_embed")
_ZERO_BIAS_NAMES = ("q_bias", "k_bias", "v_bias")


class SurrogateRecipeError(RuntimeError):
    """The surrogate recipe met a parameter it has no rule for."""


def portable_uniform(seed: int, name: str, shape: tuple[int, ...], bound: float) -> np.ndarray:
    """float32 array of ``shape`` uniform in ``(-bound, bound)``, the same bytes on every machine."""
    digest = hashlib.sha256(f"rdino-surrogate/v{SURROGATE_RECIPE}/{seed}/{name}".encode()).digest()
    n = math.prod(shape)
    raw = np.random.PCG64(int.from_bytes(digest[:16], "little")).random_raw(n)
    k = (np.asarray(raw, dtype=np.uint64) >> np.uint64(40)).astype(np.float64)
    u = (k + 0.5) * (2.0 ** -24)
    return ((2.0 * u - 1.0) * float(bound)).astype(np.float32).reshape(shape)


def _uniform_bound_for_std(std: float) -> float:
    return std * math.sqrt(3.0)


def _block_index(name: str) -> int | None:
    m = re.match(r"blocks\.(\d+)\.", name)
    return int(m.group(1)) if m else None


def _rule(model: torch.nn.Module, name: str, param: torch.Tensor) -> tuple[str, float]:
    """('uniform', bound) or ('constant', value) for one named parameter of a timm Eva/ViT."""
    module_name, _, leaf = name.rpartition(".")
    module = model.get_submodule(module_name) if module_name else model
    if isinstance(module, torch.nn.LayerNorm):
        return ("constant", 1.0) if leaf == "weight" else ("constant", 0.0)
    if isinstance(module, torch.nn.Linear):
        if leaf == "bias":
            return "constant", 0.0
        std = _LINEAR_STD
        block = _block_index(name)
        if block is not None and (name.endswith("attn.proj.weight") or name.endswith("mlp.fc2.weight")):
            std = std / math.sqrt(2.0 * (block + 1))
        return "uniform", _uniform_bound_for_std(std)
    if isinstance(module, torch.nn.Conv2d):
        fan_in = module.in_channels // module.groups * math.prod(module.kernel_size)
        return "uniform", 1.0 / math.sqrt(fan_in)
    if leaf in _TOKEN_NAMES and not module_name:
        return "uniform", _uniform_bound_for_std(_LINEAR_STD)
    if leaf in ("gamma_1", "gamma_2") and getattr(module, "init_values", None) is not None:
        return "constant", float(module.init_values)
    if leaf in _ZERO_BIAS_NAMES:
        return "constant", 0.0
    raise SurrogateRecipeError(
        f"surrogate recipe v{SURROGATE_RECIPE} has no rule for parameter {name!r} {tuple(param.shape)} of "
        f"{type(module).__name__}; add one in rewarding_dino_gym/surrogate.py (and bump SURROGATE_RECIPE) rather "
        "than letting torch's CPU-dependent init fill it")


def surrogate_state_dict(model: torch.nn.Module, seed: int) -> dict[str, torch.Tensor]:
    """The recipe's weights for every parameter of ``model`` (the model is not modified)."""
    state: dict[str, torch.Tensor] = {}
    for name, param in model.named_parameters():
        kind, value = _rule(model, name, param)
        shape = tuple(param.shape)
        if kind == "uniform":
            arr = portable_uniform(seed, name, shape, value)
        else:
            arr = np.full(shape, value, dtype=np.float32)
        state[name] = torch.from_numpy(arr)
    return state


def build_surrogate(timm_module: object, name: str, seed: int, **kwargs: object) -> torch.nn.Module:
    """``timm.create_model(name, pretrained=False, **kwargs)`` with every parameter set by the portable recipe.

    Buffers are left to timm: the fingerprint hashes the ``state_dict``, and the persistent buffers of these
    models (none in DINOv3 S/16; RoPE periods are non-persistent) are deterministic constants, checked below.
    """
    model = timm_module.create_model(name, pretrained=False, **kwargs)  # type: ignore[attr-defined]
    state = surrogate_state_dict(model, seed)
    persistent = set(model.state_dict()) - set(state)
    for key in sorted(persistent):
        buf = model.state_dict()[key]
        if buf.is_floating_point() and buf.numel() > 1 and torch.unique(buf).numel() > 1:
            raise SurrogateRecipeError(f"persistent buffer {key!r} of {name} is not a constant; the surrogate "
                                       "recipe cannot vouch for its bytes across machines")
    missing, unexpected = model.load_state_dict(state, strict=False)
    if unexpected or set(missing) != persistent:
        raise SurrogateRecipeError(f"surrogate state did not match {name}: missing {missing}, unexpected {unexpected}")
    return model

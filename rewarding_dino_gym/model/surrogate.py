"""The seeded surrogate encoder's weights, bit-identical on every machine: the portable part every family shares.

Pretrained weights cannot be had everywhere, so the library can stand in a random-init model of the same
architecture. Heads are bound to their encoder by a fingerprint of its exact weights, so those weights must be
the same bytes on every CPU, thread count and OS. torch's random ops are not: under one seed,
``uniform_``/``trunc_normal_``/``erfinv_`` give other last bits per ``ATEN_CPU_CAPABILITY`` (default, avx2,
avx512). So no torch (and no libm or vectorised transcendental) function is on the path.

The recipe, per parameter of the model (buffers are timm's deterministic constants, checked):

* a stream of raw 64-bit draws from numpy's PCG64, seeded with the first 128 bits of
  ``sha256("<family stream>/<seed>/<parameter name>")``. Raw bit-generator output is stable across platforms and
  numpy versions (NEP 19); ``Generator`` float methods are not promised to be;
* the top 24 bits ``k`` of each draw give ``u = (k + 0.5) / 2**24`` exactly, and the value is
  ``(2u - 1) * bound`` computed in float64 (basic IEEE arithmetic, correctly rounded everywhere), then
  rounded to float32. ``bound`` is a Python float built with ``math.sqrt`` (correctly rounded, IEEE 754);
* the scales follow timm's own init, with a uniform of the same std in place of the truncated normal. The family's
  module says which parameters get which values first (:attr:`~.families.base.EncoderFamily.surrogate_rule`:
  tokens, layer scales, depth-scaled projections); the shared rules here cover the rest: Linear weights std 0.02
  and biases 0, the patch-embedding convolution uniform in ``±1/sqrt(fan_in)`` (PyTorch's Conv default),
  LayerNorm weight 1 and bias 0.

Each family versions its own recipe (:attr:`~.families.base.EncoderFamily.surrogate_recipe`, recorded in every
head). A parameter no rule knows raises :class:`SurrogateRecipeError` rather than being left to torch, so a timm
change that adds one cannot silently make the weights CPU-dependent again.
"""

from __future__ import annotations

import hashlib
import math
import re
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from rewarding_dino_gym._deprecated import moved_names

if TYPE_CHECKING:
    from rewarding_dino_gym.model.families.base import EncoderFamily, Rule

LINEAR_STD = 0.02

# 0.2 had one recipe version for its one family; each family now has its own (EncoderFamily.surrogate_recipe)
__getattr__ = moved_names(__name__, {"SURROGATE_RECIPE": "rewarding_dino_gym.model.families.dinov3:SURROGATE_RECIPE"})


class SurrogateRecipeError(RuntimeError):
    """The surrogate recipe met a parameter it has no rule for."""


def portable_uniform(seed: int, name: str, shape: tuple[int, ...], bound: float, *, stream: str) -> np.ndarray:
    """float32 values uniform in ``(-bound, bound)``, the same bytes on every machine (the module doc's recipe).

    Args:
        seed: the surrogate's seed.
        name: the parameter's name (its own stream: values do not depend on the other parameters).
        shape: the array's shape.
        bound: the half-width.
        stream: the family's key prefix (:attr:`~.families.base.EncoderFamily.surrogate_stream`), so that two
            families' parameters of one name draw other values.

    Returns:
        float32 array of ``shape``.

    Example:
        >>> a = portable_uniform(0, "blocks.0.attn.qkv.weight", (2, 3), 0.5, stream="demo")
        >>> a.dtype, a.shape, bool(abs(a).max() < 0.5)
        (dtype('float32'), (2, 3), True)
        >>> (a == portable_uniform(0, "blocks.0.attn.qkv.weight", (2, 3), 0.5, stream="demo")).all()
        np.True_
    """
    digest = hashlib.sha256(f"{stream}/{seed}/{name}".encode()).digest()
    n = math.prod(shape)
    raw = np.random.PCG64(int.from_bytes(digest[:16], "little")).random_raw(n)
    k = (np.asarray(raw, dtype=np.uint64) >> np.uint64(40)).astype(np.float64)
    u = (k + 0.5) * (2.0 ** -24)
    return ((2.0 * u - 1.0) * float(bound)).astype(np.float32).reshape(shape)


def uniform_bound_for_std(std: float) -> float:
    """The half-width of the uniform distribution with a given standard deviation.

    Args:
        std: the standard deviation.

    Returns:
        ``std * sqrt(3)``.
    """
    return std * math.sqrt(3.0)


def block_index(name: str) -> int | None:
    """The block a parameter belongs to.

    Args:
        name: a parameter's state-dict name.

    Returns:
        ``i`` for a parameter of ``blocks.i``; None outside the blocks.

    Example:
        >>> block_index("blocks.3.mlp.fc2.weight"), block_index("cls_token")
        (3, None)
    """
    m = re.match(r"blocks\.(\d+)\.", name)
    return int(m.group(1)) if m else None


def owner(model: torch.nn.Module, name: str) -> tuple[torch.nn.Module, str, str]:
    """The module holding a parameter.

    Args:
        model: the model.
        name: the parameter's state-dict name.

    Returns:
        ``(module, its name, the parameter's own name)``; the module is ``model`` itself (name ``""``) for a
        top-level parameter.
    """
    module_name, _, leaf = name.rpartition(".")
    return (model.get_submodule(module_name) if module_name else model), module_name, leaf


def shared_rule(model: torch.nn.Module, name: str) -> Rule | None:
    """The surrogate rules of every family's layers: LayerNorm, Linear, the patch-embedding Conv2d.

    Args:
        model: the model being initialised.
        name: the parameter's state-dict name.

    Returns:
        LayerNorm weight 1 and bias 0; Linear bias 0 and weight uniform of std 0.02; Conv2d uniform in
        ``±1/sqrt(fan_in)``; None: the parameter is not one of these layers'.
    """
    module, _, leaf = owner(model, name)
    if isinstance(module, torch.nn.LayerNorm):
        return ("constant", 1.0) if leaf == "weight" else ("constant", 0.0)
    if isinstance(module, torch.nn.Linear):
        return ("constant", 0.0) if leaf == "bias" else ("uniform", uniform_bound_for_std(LINEAR_STD))
    if isinstance(module, torch.nn.Conv2d):
        fan_in = module.in_channels // module.groups * math.prod(module.kernel_size)
        return "uniform", 1.0 / math.sqrt(fan_in)
    return None


def _rule(model: torch.nn.Module, name: str, param: torch.Tensor, family: EncoderFamily) -> Rule:
    """The family's rule for one parameter, else the shared one, else an error (never torch's init)."""
    rule = family.surrogate_rule(model, name, param) or shared_rule(model, name)
    if rule is None:
        module, _, _ = owner(model, name)
        raise SurrogateRecipeError(
            f"{family.title} surrogate recipe v{family.surrogate_recipe} has no rule for parameter {name!r} "
            f"{tuple(param.shape)} of {type(module).__name__}; add one in the family's module "
            f"(rewarding_dino_gym/model/families/{family.name}.py, and bump its surrogate_recipe) rather than "
            "letting torch's CPU-dependent init fill it")
    return rule


def surrogate_state_dict(model: torch.nn.Module, seed: int, family: EncoderFamily) -> dict[str, torch.Tensor]:
    """The family's recipe weights for every parameter of a model (the model is not modified).

    Args:
        model: a timm model of the family.
        seed: the surrogate's seed.
        family: its family (rules, stream).

    Returns:
        Parameter name -> float32 CPU tensor.

    Raises:
        SurrogateRecipeError: a parameter no rule (the family's or the shared ones) knows.
    """
    state: dict[str, torch.Tensor] = {}
    for name, param in model.named_parameters():
        kind, value = _rule(model, name, param, family)
        shape = tuple(param.shape)
        if kind == "uniform":
            arr = portable_uniform(seed, name, shape, value, stream=family.surrogate_stream)
        else:
            arr = np.full(shape, value, dtype=np.float32)
        state[name] = torch.from_numpy(arr)
    return state


def build_surrogate(timm_module: Any, name: str, seed: int, family: EncoderFamily, **kwargs: Any) -> torch.nn.Module:
    """``timm.create_model(name, pretrained=False, **kwargs)`` with every parameter set by the family's recipe.

    Buffers are left to timm: the fingerprint hashes the ``state_dict``, and the persistent buffers of these
    models (none in ViT-S; RoPE periods are non-persistent) are deterministic constants, checked here.

    Args:
        timm_module: the imported ``timm`` module (imported by the caller: it is heavy).
        name: the timm model name.
        seed: the surrogate's seed.
        family: the model's family.
        **kwargs: timm build arguments (:meth:`~.families.base.EncoderFamily.build_kwargs`, ``model_kwargs``).

    Returns:
        The model, its parameters the recipe's.

    Raises:
        SurrogateRecipeError: a persistent buffer that is not a constant, or a recipe state that does not match
            the model's parameters (a parameter no rule knows raises it too).

    Example:
        >>> import timm
        >>> from rewarding_dino_gym.model.families import get_family
        >>> family = get_family("dinov3")
        >>> m = build_surrogate(timm, family.default_model, 0, family, **family.build_kwargs(32), depth=1)
        >>> len(m.blocks), m.embed_dim
        (1, 384)
    """
    model = timm_module.create_model(name, pretrained=False, **kwargs)
    state = surrogate_state_dict(model, seed, family)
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

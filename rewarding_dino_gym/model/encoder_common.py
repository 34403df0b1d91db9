"""Helpers every encoder module shares: a weights fingerprint, the device a ``device=`` names, the check of an
image batch."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


def weights_fingerprint(module: torch.nn.Module, h: Any) -> str:
    """A module's weights as an id: the same weights give the same id from any copy or format.

    Args:
        module: the model; every state-dict entry's name and float32 bytes are hashed, in name order.
        h: a ``hashlib`` hash object (sha256), possibly fed the build arguments already; updated in place.

    Returns:
        The first 16 hex digits of the digest.

    Example:
        >>> import hashlib
        >>> lin = torch.nn.Linear(2, 2)
        >>> a = weights_fingerprint(lin, hashlib.sha256())
        >>> a == weights_fingerprint(lin.double(), hashlib.sha256()), len(a)  # float64 copy, same values
        (True, 16)
    """
    for key, value in sorted(module.state_dict().items()):
        h.update(key.encode())
        h.update(value.detach().to("cpu", torch.float32).contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def resolve_device(device: str | torch.device | None = None) -> torch.device:
    """The device a ``device=`` argument names.

    Args:
        device: a ``torch.device``, its name, or ``None``/``"auto"``: CUDA when present, else CPU.

    Returns:
        The ``torch.device``.

    Example:
        >>> resolve_device("cpu")
        device(type='cpu')
    """
    if device is None or str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def check_images(images: np.ndarray, name: str = "images") -> np.ndarray:
    """Validate one view's batch of images.

    Args:
        images: the batch; it must be a uint8 ``(N, H, W, 3)`` numpy array.
        name: what the messages call it.

    Returns:
        ``images``, unchanged.

    Raises:
        TypeError: not a numpy array, or not uint8 (the message says how to convert float images).
        ValueError: not 4-d with 3 channels last.

    Example:
        >>> check_images(np.zeros((2, 32, 32, 3), np.uint8)).shape
        (2, 32, 32, 3)
        >>> check_images(np.zeros((32, 32, 3), np.uint8))
        Traceback (most recent call last):
        ...
        ValueError: images must be (N, H, W, 3) RGB, got shape (32, 32, 3)
    """
    if not isinstance(images, np.ndarray):
        raise TypeError(f"{name} must be a numpy uint8 array (N, H, W, 3), got {type(images).__name__}")
    if images.dtype != np.uint8:
        raise TypeError(f"{name} must have dtype uint8 (N, H, W, 3), got {images.dtype}; convert with "
                        "(x * 255).clip(0, 255).astype(np.uint8) for float images in [0, 1]")
    if images.ndim != 4 or images.shape[-1] != 3:
        raise ValueError(f"{name} must be (N, H, W, 3) RGB, got shape {images.shape}")
    return images

"""Process-level settings and workarounds that must run before torch, timm or MuJoCo initialise (one home)."""

from __future__ import annotations

import os
import sys


def keep_triton_out() -> bool:
    """Make ``import triton`` fail (torch then treats triton as absent) on machines without an NVIDIA driver.

    Why: triton's bundled LLVM and Mesa's llvmpipe (MuJoCo's headless EGL renderer on CPU machines) cannot live
    in one process: importing triton after a MuJoCo frame was rendered segfaults, and rendering after triton was
    imported fails with an EGL error. timm imports torchvision, which imports torch._dynamo, which imports
    triton when installed (the CUDA build of torch installs it). Triton only serves GPU ``torch.compile``, so on
    a CPU machine nothing is lost. ``RDINO_ALLOW_TRITON=1`` turns this off; it is also off when an NVIDIA
    device node exists (NVIDIA's EGL has no llvmpipe).

    Returns:
        Whether it blocked triton now (False: allowed, or imported already).
    """
    if os.environ.get("RDINO_ALLOW_TRITON") == "1" or os.path.exists("/dev/nvidiactl"):
        return False
    if "triton" in sys.modules:
        return False  # already imported by the caller; nothing we can undo
    sys.modules["triton"] = None  # type: ignore[assignment]  # "import triton" now raises ImportError
    return True


def use_headless_gl() -> None:
    """Default MuJoCo to headless EGL (``MUJOCO_GL=egl``) unless the user chose a backend, and keep triton out
    where MuJoCo will render through Mesa (:func:`keep_triton_out`).

    Called by the modules that render or import MuJoCo or Meta-World (they read the variable once, at import),
    and so before a reward model is built (its config module imports the renderer's): the one place both
    conflicting libraries meet. ``import rewarding_dino_gym`` alone (the ids' registration) changes neither.
    A value set by the user (``glfw``, ``osmesa``) is left alone.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    keep_triton_out()

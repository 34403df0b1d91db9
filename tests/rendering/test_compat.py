"""MuJoCo's EGL (Mesa llvmpipe) and the image encoder in one process, in both orders."""

from __future__ import annotations

import subprocess
import sys

import pytest

SCRIPT = """
import os, warnings
os.environ["MUJOCO_GL"] = "egl"
warnings.simplefilter("ignore")
import numpy as np
from tests.fake_envs import PointMassEnv
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.model.encoders import ImageEncoder
env = PointMassEnv(); env.reset(seed=0)
r = MultiViewRenderer(RenderSpec(cameras=("corner",), width=32, height=32))
order = {order!r}
if order == "render-first":
    f = r.render(env)[0]
enc = ImageEncoder(weights="random", image_size=32, model_kwargs={{"depth": 1}})
f = r.render(env)[0]
tokens, _ = enc.encode(f[None])
print("OK", tokens.shape[1], int(f.std() > 1))
"""


@pytest.mark.parametrize("order", ["render-first", "encoder-first"])
def test_render_and_encoder_share_a_process(order):
    out = subprocess.run([sys.executable, "-c", SCRIPT.format(order=order)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "OK 4 1" in out.stdout


ENCODER_BEFORE_ANY_RENDER_MODULE = """
import os, sys, warnings
warnings.simplefilter("ignore")
import rewarding_dino_gym  # registration only: neither MUJOCO_GL nor the triton block yet
assert "MUJOCO_GL" not in os.environ and "triton" not in sys.modules and "mujoco" not in sys.modules
from rewarding_dino_gym.model.encoders import ImageEncoder
enc = ImageEncoder(weights="random", image_size=32, model_kwargs={"depth": 1})  # torch, timm, torchvision
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.rendering.spec import RenderSpec
from tests.fake_envs import PointMassEnv
env = PointMassEnv(); env.reset(seed=0)
f = MultiViewRenderer(RenderSpec(cameras=("corner",), width=32, height=32)).render(env)[0]
tokens, _ = enc.encode(f[None])
print("OK", tokens.shape[1], int(f.std() > 1))
"""


def test_importing_the_package_changes_nothing_and_an_encoder_built_first_still_renders():
    env = {k: v for k, v in __import__("os").environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", ENCODER_BEFORE_ANY_RENDER_MODULE], capture_output=True, text=True,
                         timeout=120, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "OK 4 1" in out.stdout

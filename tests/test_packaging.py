"""The built wheel carries the shipped head: a fresh virtualenv outside the checkout steps a registered id."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w",
                          str(out), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    (whl,) = out.glob("rewarding_dino_gym-*.whl")
    return whl


def test_wheel_holds_the_registry_and_default_head(wheel):
    import json
    import zipfile

    names = set(zipfile.ZipFile(wheel).namelist())
    reg = json.loads(zipfile.ZipFile(wheel).read("rewarding_dino_gym/weights/registry.json"))
    for f in reg["models"][reg["default"]]["sha256"]:
        assert f"rewarding_dino_gym/weights/{reg['default']}/{f}" in names


def test_installed_wheel_steps_a_registered_id_outside_the_checkout(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    rel = Path(sysconfig.get_path("purelib")).relative_to(sysconfig.get_path("data"))
    site = venv / rel
    # the dependencies come from this interpreter's environment, read as a plain path: its editable-install hook
    # (a .pth file) is not run there, so `rewarding_dino_gym` can only come from the wheel
    (site / "_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    res = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
                          str(wheel)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    code = (
        "import warnings; warnings.simplefilter('ignore')\n"
        "import gymnasium as gym, numpy as np, rewarding_dino_gym\n"
        f"assert rewarding_dino_gym.__file__.startswith({str(site)!r}), rewarding_dino_gym.__file__\n"
        "env = gym.make('RewardingDINO/drawer-open-v3')\n"
        "env.reset(seed=0)\n"
        "obs, r, term, trunc, info = env.step(env.action_space.sample())\n"
        "assert np.isfinite(r) and 'rdino/potential' in info\n"
        "print('STEPPED', r)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    run = subprocess.run([str(venv / "bin" / "python"), "-c", code], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "STEPPED" in run.stdout

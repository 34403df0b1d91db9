"""Every DINOv3 weights format against an implementation that is not ours, at the real ViT-S/16 size (issue 23).

For each format, random weights are made *by the other implementation*, saved in its own format, loaded through
the project (:class:`rewarding_dino_gym.model.encoders.ImageEncoder`, i.e.
:mod:`rewarding_dino_gym.model.dinov3_formats`),
and the patch tokens compared with that implementation's own forward (fp32, CPU, 2 x 224 x 224 images and one
non-square 2 x 160 x 224 batch):

* ``transformers``: a randomly initialised ``transformers.DINOv3ViTModel`` with the released ViT-S/16 config
  (``facebook/dinov3-vits16-pretrain-lvd1689m``: 384 wide, 12 blocks, 4 registers, q/v bias), saved with
  ``save_pretrained``; reference: its ``last_hidden_state`` without CLS and registers;
* ``timm``: the same weights re-saved by timm in its own format (``model.safetensors``) and loaded as a hub
  snapshot directory would be;
* ``meta``: Meta's own ``dinov3_vits16`` from the public ``facebookresearch/dinov3`` model definition
  (``--dinov3-src``: a checkout; the commit used is recorded), every parameter drawn at random, saved as ``.pth``;
  reference: its ``forward_features(x)["x_norm_patchtokens"]``. Also writes Meta's key names and shapes to
  ``tests/data/dinov3_meta_vits16_keys.json`` (``--write-keys``), the suite's test data for the Meta key-list test.

Random LayerScale (the released init is 1e-5, which would make every block nearly the identity and hide errors)
and random q/v biases are used throughout, so every parameter shows in the output.

  python benchmarks/bench_dinov3_formats.py --dinov3-src /path/to/dinov3 [--write-keys]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch

from rewarding_dino_gym.model.encoders import ImageEncoder

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "bench_dinov3_formats"
KEYS = ROOT / "tests" / "data" / "dinov3_meta_vits16_keys.json"
NAME = "vit_small_patch16_dinov3.lvd1689m"
#: the biases are random here, so the project builds the encoder with them (the released ViT-S/16's are zero)
KWARGS = {"qkv_bias": True}


def randomise(model: torch.nn.Module, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if p.ndim == 1 and ("lambda" in name or "gamma" in name or "ls" in name):
                p.copy_(0.5 + 0.5 * torch.rand(p.shape, generator=g))
            else:
                p.copy_(0.05 * torch.randn(p.shape, generator=g) + (1.0 if name.endswith("norm.weight") else 0.0))


def batches(seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (2, 224, 224, 3), dtype=np.uint8), rng.integers(0, 256, (2, 160, 224, 3),
                                                                                  dtype=np.uint8)]


def compare(enc: ImageEncoder, reference, fmt: str) -> dict:
    diffs, tokens = [], 0
    for imgs in batches():
        ours = enc.encode(imgs)[0]
        with torch.no_grad():
            ref = reference(enc.preprocess(imgs))
        diffs.append(float((ours - ref).abs().max()))
        tokens += ours.shape[0] * ours.shape[1]
        scale = float(ref.abs().max())
    return {"format": fmt, "max_abs_diff": max(diffs), "tokens_compared": tokens, "token_abs_max": scale}


def transformers_rows(tmp: Path) -> list[dict]:
    from transformers import DINOv3ViTConfig, DINOv3ViTModel

    cfg = DINOv3ViTConfig(num_register_tokens=4, query_bias=True, value_bias=True, key_bias=False)
    hf = DINOv3ViTModel(cfg).eval()
    randomise(hf, 1)
    hf.save_pretrained(tmp / "hf")
    ref = lambda x: hf(pixel_values=x).last_hidden_state[:, 5:]  # noqa: E731
    enc = ImageEncoder(NAME, weights=str(tmp / "hf"), image_size=224, model_kwargs=KWARGS)
    rows = [compare(enc, ref, "transformers (save_pretrained directory)")]
    from safetensors.torch import save_file

    (tmp / "timm").mkdir()
    save_file({k: v.contiguous() for k, v in enc.model.state_dict().items()}, str(tmp / "timm" / "model.safetensors"))
    enc2 = ImageEncoder(NAME, weights=str(tmp / "timm"), image_size=224, model_kwargs=KWARGS)
    rows.append(compare(enc2, ref, "timm (model.safetensors, hub snapshot layout)"))
    rows[-1]["same_fingerprint_as_transformers"] = enc2.fingerprint == enc.fingerprint
    return rows


def meta_rows(tmp: Path, src: Path, write_keys: bool, commit: str = "unknown") -> list[dict]:
    sys.path.insert(0, str(src))
    from dinov3.hub.backbones import dinov3_vits16

    meta = dinov3_vits16(pretrained=False).eval()
    randomise(meta, 2)
    sd = meta.state_dict()
    torch.save(sd, tmp / "dinov3_vits16_random.pth")
    commit = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip() or commit
    if write_keys:
        KEYS.parent.mkdir(parents=True, exist_ok=True)
        head = {"about": "State-dict keys and shapes of Meta's DINOv3 ViT-S/16 (dinov3.hub.backbones.dinov3_vits16, "
                         "pretrained=False), from the public model definition; test data for the Meta key-list "
                         "test. Regenerate: python benchmarks/bench_dinov3_formats.py --dinov3-src DIR --write-keys",
                "source": f"github.com/facebookresearch/dinov3@{commit}"}
        keys = ",\n".join(f"  {json.dumps(k)}: {json.dumps(list(v.shape))}" for k, v in sd.items())
        KEYS.write_text(json.dumps(head, indent=1)[:-2] + ',\n "keys": {\n' + keys + "\n }\n}\n")
    ref = lambda x: meta.forward_features(x)["x_norm_patchtokens"]  # noqa: E731
    enc = ImageEncoder(NAME, weights=str(tmp / "dinov3_vits16_random.pth"), image_size=224, model_kwargs=KWARGS)
    row = compare(enc, ref, "meta (.pth, Meta's own model definition)")
    row["dinov3_commit"] = commit
    return [row]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dinov3-src", type=Path, help="a checkout of github.com/facebookresearch/dinov3 (Meta rows)")
    p.add_argument("--dinov3-commit", default="unknown", help="the checkout's commit, if it is not a git repo")
    p.add_argument("--write-keys", action="store_true", help=f"write Meta's key list to {KEYS.relative_to(ROOT)}")
    a = p.parse_args()
    torch.set_num_threads(2)
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as d:
        rows = transformers_rows(Path(d))
        if a.dinov3_src:
            rows += meta_rows(Path(d), a.dinov3_src, a.write_keys, a.dinov3_commit)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "results.json").write_text(json.dumps(rows, indent=1) + "\n")
    lines = ["| format | max abs difference | tokens compared | largest |token| |", "|---|---|---|---|"]
    lines += [f"| {r['format']} | {r['max_abs_diff']:.2e} | {r['tokens_compared']} | {r['token_abs_max']:.2f} |"
              for r in rows]
    (OUT / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""One precision rule: auto means bf16 only where native, every stage takes it, caches and reports record it,
and a cache embedded in one precision agrees with the other within the measured tolerance."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from rewarding_dino_gym.features.embed import EmbedConfig, embed
from rewarding_dino_gym.model import precision
from tests.conftest import TINY
from tests.synthetic import write_fake_dataset


def test_auto_is_bf16_only_where_native(monkeypatch):
    monkeypatch.setattr(precision, "cpu_has_fast_bf16", lambda: False)
    assert precision.resolve_precision("auto", torch.device("cpu")) == "fp32"
    assert precision.resolve_precision("auto", "cuda:0") == "bf16"
    assert precision.resolve_precision("bf16", "cpu") == "bf16"  # forced
    monkeypatch.setattr(precision, "cpu_has_fast_bf16", lambda: True)
    assert precision.resolve_precision("auto", "cpu") == "bf16"
    assert precision.resolve_precision("fp32", "cuda") == "fp32"
    with pytest.raises(ValueError, match="unknown precision 'half'"):
        precision.resolve_precision("half", "cpu")
    with pytest.raises(ValueError, match="unknown precision"):
        EmbedConfig(dataset="x", precision="fp16")


def test_amx_counts_only_where_its_flag_is_and_the_caps_leave_it():
    assert precision.amx_usable("fma avx512_bf16 amx_bf16 amx_tile", {})
    assert precision.amx_usable("amx_bf16", {"DNNL_MAX_CPU_ISA": "AVX512_CORE_AMX"})
    assert precision.amx_usable("amx_bf16", {"DNNL_MAX_CPU_ISA": "all"})
    assert not precision.amx_usable("amx_bf16", {"DNNL_MAX_CPU_ISA": "AVX512_CORE_BF16"})
    assert not precision.amx_usable("avx512_bf16 avx512_vnni", {})  # AVX512-BF16 without AMX (e.g. Zen 4/5)
    assert not precision.amx_usable("xamx_bf16", {})  # a whole flag, not a substring


def test_isa_caps_emulating_a_cpu_without_bf16_turn_auto_to_fp32():
    assert precision.isa_caps_allow_native_bf16({})
    assert precision.isa_caps_allow_native_bf16({"DNNL_MAX_CPU_ISA": "AVX512_CORE_AMX"})
    assert not precision.isa_caps_allow_native_bf16({"DNNL_MAX_CPU_ISA": "AVX512_CORE"})
    assert not precision.isa_caps_allow_native_bf16({"DNNL_MAX_CPU_ISA": "avx2"})
    assert not precision.isa_caps_allow_native_bf16({"ATEN_CPU_CAPABILITY": "avx2"})
    code = "from rewarding_dino_gym.model.precision import resolve_precision; print(resolve_precision('auto', 'cpu'))"
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "avx2", "DNNL_MAX_CPU_ISA": "AVX512_CORE"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.stdout.split()[-1] == "fp32", out.stderr[-1500:]


def test_every_computing_stage_takes_the_flag():
    import argparse

    from rewarding_dino_gym.cli import embed as embed_mod
    from rewarding_dino_gym.cli import evaluate, quickstart, score, train

    for mod in (embed_mod, train, evaluate, score, quickstart):
        p = argparse.ArgumentParser()
        mod.add_arguments(p)
        action = next(a for a in p._actions if "--precision" in a.option_strings)
        assert action.default == "auto" and tuple(action.choices) == precision.PRECISIONS, mod.__name__


def test_cache_records_precision_and_bf16_tokens_agree_with_fp32(tmp_path, tiny_encoder, noisy_model, monkeypatch):
    """Tolerance: tokens embedded under bf16 autocast vs fp32 (1-block surrogate), scored by the same head in fp32.
    benchmarks/bench_precision.py measures the full ViT-S/16 (see README)."""
    ds = write_fake_dataset(tmp_path / "ds", episodes=2, steps=6)
    caches = {}
    for prec in ("fp32", "bf16"):
        cfg = EmbedConfig(dataset=ds, out=tmp_path / prec, encoder_weights="random", encoder_kwargs=TINY,
                          precision=prec, batch_size=4, device="cpu")
        caches[prec] = embed(cfg, encoder=tiny_encoder, progress=False)
        assert caches[prec].meta["precision"] == prec and caches[prec].meta["bf16"] == (prec == "bf16")
    assert tiny_encoder.bf16 is False  # the stage's precision applied for its run only
    cams = caches["fp32"].cameras[:2]
    goal = noisy_model.goal_embedding("reach the green ball")
    scores = {}
    for prec, cache in caches.items():
        tok = torch.from_numpy(np.stack([cache.tokens[c][:] for c in cams], 1).astype(np.float32))
        with torch.inference_mode():
            scores[prec] = noisy_model.head(tok, goal).float().numpy()
    spread = np.ptp(scores["fp32"])
    assert spread > 0
    assert np.abs(scores["bf16"] - scores["fp32"]).max() < 0.05 * spread

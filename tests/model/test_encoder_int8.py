"""The image encoder's int8 precision (ONNX Runtime dynamic int8, :mod:`rewarding_dino_gym.model.fast_inference`) as
wired in: what ``auto`` picks, that ``fp32`` is today's eager path, that int8 tokens and a head's scores stay within
their derived bounds, what caches and heads record, and that a head made from fp32 tokens runs under int8.

Tolerances. The surrogate as built has timm's layer-scale init of 1e-5, so each block adds ~1e-5 of the token and
int8's rounding of it (``fast_inference.int8_relative_error_bound``: ~0.024 of a block's output at one block) moves
the tokens by ~1e-7: below float32 reordering, so the surrogate's int8 tokens and scores must pass the float32
tolerance (``tests/tolerances.py``). The *stress* copy (layer-scales 1: the block is half the token) shows the int8
error itself: above float32 reordering (it really is int8) and within the bound.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from rewarding_dino_gym.features.embed import CACHE_NAME, EmbedConfig, FeatureCache, embed
from rewarding_dino_gym.model import precision
from rewarding_dino_gym.model.encoders import ImageEncoder
from rewarding_dino_gym.model.precision import cache_precision, check_cache_precision
from tests.conftest import TINY, tiny_config
from tests.synthetic import random_images, surrogate_encoder, write_fake_dataset
from tests.tolerances import assert_float32_close

SIZE = 32
needs_ort = pytest.mark.skipif(not precision.int8_available(), reason="the int8 path needs the fast extra "
                               "(onnxruntime, onnx, onnxscript): pip install 'rewarding_dino_gym[fast]'")


@pytest.fixture(scope="module")
def onnx_root(tmp_path_factory):
    return tmp_path_factory.mktemp("onnx")


@pytest.fixture(autouse=True)
def _onnx_cache_in_tmp(onnx_root, monkeypatch):
    monkeypatch.setenv("RDINO_ONNX_CACHE", str(onnx_root))  # exports shared by this module's tests, not ~/.cache


def _images(n: int, seed: int = 0) -> np.ndarray:
    return random_images(n, SIZE, seed)


def _encoder(precision_: str = "fp32", layer_scale: float | None = None) -> ImageEncoder:
    enc = surrogate_encoder(SIZE, TINY, layer_scale)
    enc.precision = precision_
    return enc


def _rel(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a.double() - b.double()).norm() / b.double().norm())


# ------------------------------------------------------------------------------------------ the rule
def test_auto_is_int8_only_for_the_surrogate_on_a_cpu_with_onnxruntime(monkeypatch):
    resolve = precision.resolve_encoder_numerics
    monkeypatch.setattr(precision, "cpu_has_fast_bf16", lambda: False)
    monkeypatch.setattr(precision, "cpu_has_amx", lambda: False)
    monkeypatch.setattr(precision, "int8_available", lambda: True)
    assert resolve("auto", "cpu", "random") == "int8"
    for real in ("hub", "hf-hub:facebook/dinov3-vits16-pretrain-lvd1689m", "/models/dinov3.pth", "torch-hub", None):
        assert resolve("auto", "cpu", real) == "fp32", real  # real weights: not until a real head is checked
    assert resolve("auto", "cuda:0", "random") == "bf16"
    assert resolve("int8", "cpu", "hub") == "int8"  # asked for by name: any weights
    assert (resolve("fp32", "cpu", "random"), resolve("bf16", "cpu", "random")) == ("fp32", "bf16")
    assert precision.resolve_precision("int8", "cpu") == "fp32"  # a head's: int8 is the encoder's only
    with pytest.raises(ValueError, match=r"'int8' is a CPU path.*'cuda'.*'bf16' or 'fp32'"):
        resolve("int8", "cuda", "random")
    monkeypatch.setattr(precision, "cpu_has_fast_bf16", lambda: True)
    assert resolve("auto", "cpu", "random") == "int8"  # AVX512-BF16 without AMX: int8 is the faster there
    assert resolve("auto", "cpu", "hub") == "bf16"  # real weights: native bf16, never int8 from auto
    monkeypatch.setattr(precision, "cpu_has_amx", lambda: True)
    assert resolve("auto", "cpu", "random") == "bf16"  # AMX: bf16 stays first (int8 against it unmeasured)
    monkeypatch.setattr(precision, "cpu_has_amx", lambda: False)
    monkeypatch.setattr(precision, "cpu_has_fast_bf16", lambda: False)
    monkeypatch.setattr(precision, "int8_available", lambda: False)
    assert resolve("auto", "cpu", "random") == "fp32"  # no onnxruntime: as before the fast path
    with pytest.raises(ValueError, match=r"'int8' needs onnxruntime.*pip install 'rewarding_dino_gym\[fast\]'"):
        resolve("int8", "cpu", "random")
    assert _encoder("auto").precision == "fp32"
    with pytest.raises(ValueError, match=r"unknown precision 'int4'.*'int8'"):
        resolve("int4", "cpu", "random")


def test_the_probe_says_whether_onnxruntime_imports(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_onnxruntime(name, *args, **kwargs):
        if name == "onnxruntime":
            raise ImportError("No module named 'onnxruntime'")
        return real_import(name, *args, **kwargs)

    precision.int8_available.cache_clear()
    try:
        monkeypatch.setattr(builtins, "__import__", no_onnxruntime)
        assert precision.int8_available() is False
    finally:
        monkeypatch.setattr(builtins, "__import__", real_import)
        precision.int8_available.cache_clear()


def test_fp32_is_exactly_todays_eager_path():
    enc = _encoder("fp32")
    images = _images(3)
    tokens, grid = enc.encode(images)
    with torch.inference_mode():
        eager = enc.model.forward_features(enc.preprocess(images))[:, enc.num_prefix_tokens :].float()
    torch.testing.assert_close(tokens, eager, rtol=0, atol=0)
    assert grid == (2, 2) and enc._fast is None and enc.precision_record() == {"precision": "fp32"}
    assert enc.spec.numerics == "fp32"
    enc.bf16 = True
    assert enc.precision == "bf16"
    enc.bf16 = False
    assert enc.precision == "fp32"
    with pytest.raises(ValueError, match="bf16=True and precision='int8' ask for two precisions"):
        ImageEncoder(weights="random", image_size=SIZE, model_kwargs=TINY, bf16=True, precision="int8")


# ------------------------------------------------------------------------------------------ the tokens
@needs_ort
def test_int8_tokens_are_fp32_within_the_derived_bounds():
    fp32, int8 = _encoder("fp32"), _encoder("int8")
    images = _images(4, seed=1)
    ref, grid = fp32.encode(images)
    tokens, int8_grid = int8.encode(images)
    assert int8_grid == grid and tokens.shape == ref.shape == (4, 4, 384) and tokens.dtype == torch.float32
    assert int8._fast is not None and int8._fast.path == "ort-int8" and int8.calls == 1
    assert_float32_close(tokens.numpy(), ref.numpy())  # the surrogate's blocks are ~1e-5 of a token
    from rewarding_dino_gym.model import fast_inference as fi

    stress_fp32, stress_int8 = _encoder("fp32", layer_scale=1.0), _encoder("int8", layer_scale=1.0)
    err = _rel(stress_int8.encode(images)[0], stress_fp32.encode(images)[0])
    assert 10 * fi.FP32_VERIFY_REL < err <= fi.int8_relative_error_bound(1)


@needs_ort
def test_the_same_head_scores_int8_tokens_as_fp32_ones(text_encoder):
    from rewarding_dino_gym.model.reward_model import RewardModel

    views = [_images(6, seed=s) for s in (2, 3)]
    for layer_scale in (None, 1.0):
        fp32 = RewardModel.from_config(tiny_config(), image_encoder=_encoder("fp32", layer_scale),
                                       text_encoder=text_encoder)
        g = torch.Generator().manual_seed(0)
        with torch.no_grad():  # a head whose scores differ visibly between frames
            for p in fp32.head.parameters():
                p.add_(torch.randn(p.shape, generator=g) * 0.05)
        ref = fp32.score(views, "open the drawer")
        fp32.image_encoder.precision = "int8"
        got = fp32.score(views, "open the drawer")
        assert np.ptp(ref) > 0
        if layer_scale is None:  # the surrogate: float32 reordering
            assert_float32_close(got, ref)
        else:  # stress: int8's error, and a bound like bf16's (tests/model/test_precision.py)
            assert 0 < np.abs(got - ref).max() < 0.05 * np.ptp(ref)


@needs_ort
def test_the_session_follows_torchs_thread_count_and_is_remade_in_a_copy():
    enc = _encoder("int8")
    threads = torch.get_num_threads()
    a, _ = enc.encode(_images(2))
    first = enc._fast
    assert first.threads == threads
    enc.encode(_images(2))
    assert enc._fast is first  # same count: same backend, same sessions
    try:
        torch.set_num_threads(1)
        b, _ = enc.encode(_images(2))
        assert enc._fast is not first and enc._fast.threads == 1
        (sess,) = enc._fast._sessions.values()
        assert sess.get_session_options().intra_op_num_threads == 1
    finally:
        torch.set_num_threads(threads)
    assert_float32_close(b.numpy(), a.numpy())
    enc.encode(_images(2))
    assert enc._fast.threads == threads
    import copy

    twin = copy.deepcopy(enc)  # gymnasium deep-copies a wrapper's model: a session cannot be copied, so it is remade
    assert twin._fast is None and twin.precision == "int8"
    torch.testing.assert_close(twin.encode(_images(2))[0], enc.encode(_images(2))[0], rtol=0, atol=0)


# ------------------------------------------------------------------------------------------ the records
@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return write_fake_dataset(tmp_path_factory.mktemp("ds"), episodes=3, steps=6)


def _embed_cfg(ds, out, prec: str) -> EmbedConfig:
    return EmbedConfig(dataset=ds, out=out, encoder_weights="random", encoder_kwargs=TINY, precision=prec,
                       batch_size=4, device="cpu")


@needs_ort
def test_an_int8_cache_records_its_path_and_refuses_fp32(dataset, tmp_path, tiny_encoder):
    from rewarding_dino_gym.model import fast_inference as fi

    cache = embed(_embed_cfg(dataset, tmp_path / "int8", "int8"), encoder=tiny_encoder, progress=False)
    assert tiny_encoder.precision == "fp32"  # the stage's precision, for its run only
    meta = cache.meta
    assert (cache.precision, meta["precision"], meta["bf16"]) == ("int8", "int8", False)
    path = meta["encoder_path"]
    assert (path["path"], path["recipe"], path["opset"], path["int8"]) == ("ort-int8", fi.FAST_RECIPE, fi.OPSET,
                                                                           fi.INT8_RECIPE)
    assert set(path["versions"]) >= {"torch", "onnxruntime", "onnx"} and path["checks"]["32x32"] < 1e-4
    assert meta["encoder"]["numerics"] == "fp32"  # the model a head binds to: int8 is the run's precision
    fp32 = embed(_embed_cfg(dataset, tmp_path / "fp32", "fp32"), encoder=tiny_encoder, progress=False)
    assert "encoder_path" not in fp32.meta and fp32.precision == "fp32"
    for cam in cache.cameras:
        assert_float32_close(cache.tokens[cam][:].astype(np.float32), fp32.tokens[cam][:].astype(np.float32),
                             terms=10)  # float16 storage: 2**-11 relative, 5 x FLOAT32_REL
    with pytest.raises(ValueError, match=r"another precision \(precision: int8 vs fp32\)"):
        embed(_embed_cfg(dataset, tmp_path / "int8", "fp32"), encoder=tiny_encoder, progress=False)
    with pytest.raises(ValueError, match=r"holds int8 tokens, but precision='fp32' asks for fp32 tokens"):
        check_cache_precision(cache, "fp32")
    check_cache_precision(cache, "int8")
    check_cache_precision(cache, "auto")  # taken as it is; reports print it


def test_an_old_cache_reads_as_fp32(dataset, tmp_path, tiny_encoder):
    cache = embed(_embed_cfg(dataset, tmp_path / "old", "fp32"), encoder=tiny_encoder, progress=False)
    meta = json.loads((cache.root / CACHE_NAME).read_text())
    for key in ("precision", "bf16"):  # before the precision rule, and before bf16
        del meta[key]
    (cache.root / CACHE_NAME).write_text(json.dumps(meta))
    old = FeatureCache(cache.root)
    assert old.precision == "fp32" and cache_precision({"bf16": True}) == "bf16"
    check_cache_precision(old, "fp32")
    with pytest.raises(ValueError, match="holds fp32 tokens, but precision='int8'"):
        check_cache_precision(old, "int8")
    resumed = embed(_embed_cfg(dataset, tmp_path / "old", "fp32"), encoder=tiny_encoder, progress=False)
    assert resumed.precision == "fp32"  # an fp32 run resumes it


@needs_ort
@pytest.mark.filterwarnings("ignore::rewarding_dino_gym.common.warning_types.SurrogateEncoderWarning")
def test_a_head_made_from_fp32_tokens_scores_under_int8_and_one_from_int8_records_it(dataset, tmp_path,
                                                                                      tiny_model, text_encoder):
    from rewarding_dino_gym.hub.load import load_head
    from rewarding_dino_gym.training.loop import TrainConfig, setup

    path = tiny_model.save_pretrained(tmp_path / "m")
    views = [_images(5, seed=s) for s in (4, 5)]
    ref = tiny_model.score(views, "open the drawer")
    model = load_head(str(path), precision="int8")
    assert model.image_encoder.precision == "int8" and model.config.encoder.numerics == "fp32"
    assert_float32_close(model.score(views, "open the drawer"), ref)
    assert load_head(str(path), precision="fp32").image_encoder.precision == "fp32"
    cache = embed(_embed_cfg(dataset, tmp_path / "int8", "int8"), progress=False)
    s = setup(TrainConfig(features=cache.root, out=tmp_path / "run", epochs=1, pairs_per_epoch=64, batch_size=32,
                          val_pairs=64, device="cpu", precision="fp32", seed=0))
    meta = s.model.config.metadata
    assert meta["embedding_precision"] == "int8" and meta["embedding_path"]["path"] == "ort-int8"
    assert s.model.config.encoder.numerics == "fp32"  # binds to the fp32 encoder like any other head


@needs_ort
@pytest.mark.filterwarnings("ignore::rewarding_dino_gym.common.warning_types.SurrogateEncoderWarning")
def test_rdino_embed_takes_int8(dataset, tmp_path, capsys):
    from rewarding_dino_gym.cli.main import main

    out = tmp_path / "cli"
    rc = main(["embed", str(dataset), "--out", str(out), "--encoder-weights", "random", "--encoder-kwargs",
               json.dumps(TINY), "--precision", "int8", "--device", "cpu", "--batch-size", "4"])
    assert rc == 0 and FeatureCache(out).precision == "int8"
    assert "encoder precision: int8 (ort-int8, recipe r1" in capsys.readouterr().out

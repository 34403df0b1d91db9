"""``rdino compress``: a PCA-compressed feature cache whose trained head folds back into an exact full-token head.

A float16 patch-token cache at paper scale (809,886 images x 1024 tokens x 384 dims at 512 px) is ~637 GB. Here
each view slot's tokens are projected onto their top ``k`` principal components, ``z = P (x - mu)`` (``P`` is
``k x D`` with orthonormal rows), and stored as float16 ``k``-dim tokens: ``D / k`` times smaller. The head is
then trained on ``z`` with ``k``-input 1x1 convolutions ``W z + b``; since ``W z + b = (W P) x + (b - W P mu)``,
:func:`fold_into_head` turns it into an ordinary head on full tokens that computes the same function (to float
rounding), so the saved model loads and runs like any other: the encoder, wrapper and evaluation never see PCA.

Why per view *slot*, not per camera: each of the head's view slots has its own 1x1 convolution, and the fold
needs one projection per convolution. Slot 0 is the gripper camera; slot 1 takes every other camera (the paper
draws the second view from several scene cameras), so its PCA is fitted on the pooled tokens of those cameras.
With one camera per slot this is a PCA per camera.

The PCA is exact (covariance of a seeded sample of rows, ``numpy.linalg.eigh``), streamed in chunks; the
projection is applied in float64 and stored in float16. Surrogate tokens may compress differently from
DINOv3's: measure the accuracy cost on real features before trusting a ``k``.

Example:
    A tiny cache (4 frames, a 1-block random encoder at 32 px) compressed to 8 dims:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from rewarding_dino_gym.collect.collector import CollectConfig, collect
    >>> from rewarding_dino_gym.features.compress import CompressConfig, compress
    >>> from rewarding_dino_gym.features.embed import EmbedConfig, embed
    >>> from rewarding_dino_gym.rendering.spec import RenderSpec
    >>> root = Path(tempfile.mkdtemp()) / "data"
    >>> _ = collect(CollectConfig(out=root, random_episodes=1, expert_episodes=0, max_steps=4,
    ...                           render=RenderSpec(width=32, height=32)), progress=False)
    >>> full = embed(EmbedConfig(dataset=root, encoder_weights="random", encoder_kwargs={"depth": 1}), progress=False)
    >>> cache = compress(CompressConfig(features=full.root, k=8, sample_rows=4), progress=False)
    >>> full.tokens["gripperPOV"].shape[-1], cache.tokens["gripperPOV"].shape[-1]
    (384, 8)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import safe_open
from safetensors.numpy import save_file
from tqdm import tqdm

from rewarding_dino_gym.collect.dataset import run_relative
from rewarding_dino_gym.features.cache_files import CACHE_NAME, check_disk, open_tokens, save_atomic
from rewarding_dino_gym.features.embed import FeatureCache
from rewarding_dino_gym.model.head import HeadConfig, RewardHead
from rewarding_dino_gym.rendering.spec import RenderSpec

PCA_NAME = "pca.safetensors"


@dataclass
class CompressConfig:
    """What ``rdino compress`` writes.

    Attributes:
        features: a full feature cache (``rdino embed``).
        k: principal components kept per view slot (the stored token dimension).
        out: the compressed cache directory (default ``<features>-pca<k>``).
        sample_rows: cache rows per camera sampled (seeded) to fit the PCA; every token of a sampled row is used.
        seed: seeds the row sample.
        gripper_camera: the camera of view slot 0 (default: the dataset's); all other cameras share slot 1.
        chunk_rows: rows read per step (bounds memory).

    Raises:
        ValueError: ``k``, ``sample_rows`` or ``chunk_rows`` below 1.
    """

    features: Path
    k: int = 32
    out: Path | None = None
    sample_rows: int = 2048
    seed: int = 0
    gripper_camera: str | None = None
    chunk_rows: int = 512

    def __post_init__(self) -> None:
        self.features = Path(self.features)
        self.out = Path(self.out) if self.out else self.features.with_name(f"{self.features.name}-pca{self.k}")
        if self.k < 1:
            raise ValueError(f"k must be >= 1, got {self.k}")
        if self.sample_rows < 1 or self.chunk_rows < 1:
            raise ValueError("sample_rows and chunk_rows must be >= 1")


@dataclass
class PCAProjection:
    """One projection per view slot: ``z = (x - mean[v]) @ components[v].T``.

    Attributes:
        slots: cameras of each view slot (slot 0: the gripper camera).
        mean: ``(V, D)`` float64.
        components: ``(V, k, D)`` float64, orthonormal rows, by decreasing variance.
        explained: ``(V,)`` fraction of the token variance the ``k`` components keep.

    Example:
        >>> tokens = {"gripperPOV": np.random.default_rng(0).normal(size=(6, 4, 16)),
        ...           "corner": np.random.default_rng(1).normal(size=(6, 4, 16))}
        >>> pca = fit_pca(tokens, [["gripperPOV"], ["corner"]], k=3, sample_rows=6, seed=0)
        >>> pca.k, pca.full_dim, pca.slot_of("corner"), pca.project(tokens["corner"], "corner").shape
        (3, 16, 1, (6, 4, 3))
    """

    slots: list[list[str]]
    mean: np.ndarray
    components: np.ndarray
    explained: np.ndarray

    @property
    def k(self) -> int:
        """The compressed token dimension."""
        return int(self.components.shape[1])

    @property
    def full_dim(self) -> int:
        """The encoder's token dimension D."""
        return int(self.components.shape[2])

    def slot_of(self, camera: str) -> int:
        """The view slot a camera's tokens are projected in.

        Args:
            camera: a camera of the cache.

        Returns:
            The slot index.

        Raises:
            ValueError: the camera is in no slot.
        """
        for v, cams in enumerate(self.slots):
            if camera in cams:
                return v
        raise ValueError(f"camera {camera!r} is in no view slot of this PCA ({self.slots})")

    def project(self, tokens: np.ndarray, camera: str) -> np.ndarray:
        """Project tokens onto their slot's components.

        Args:
            tokens: ``(..., D)`` tokens of ``camera``.
            camera: their camera.

        Returns:
            ``(..., k)`` float64.

        Raises:
            ValueError: the camera is in no slot.
        """
        v = self.slot_of(camera)
        return (np.asarray(tokens, np.float64) - self.mean[v]) @ self.components[v].T

    def save(self, path: Path) -> None:
        """Write the projection as safetensors (the slots in its metadata).

        Args:
            path: the file (``pca.safetensors`` in a compressed cache).
        """
        save_file({"mean": self.mean, "components": self.components, "explained": self.explained}, str(path),
                  metadata={"slots": json.dumps(self.slots)})

    @classmethod
    def load(cls, path: Path) -> PCAProjection:
        """Read a projection :meth:`save` wrote.

        Args:
            path: the file.

        Returns:
            The projection.
        """
        with safe_open(str(path), framework="numpy") as f:
            slots = json.loads(f.metadata()["slots"])
            return cls(slots, f.get_tensor("mean"), f.get_tensor("components"), f.get_tensor("explained"))


def view_slots(cameras: list[str], gripper_camera: str) -> list[list[str]]:
    """The head's view slots over a cache's cameras: the gripper camera, then every other camera.

    Args:
        cameras: the cache's cameras.
        gripper_camera: view slot 0's camera.

    Returns:
        ``[[gripper_camera], others]``.

    Raises:
        ValueError: the gripper camera is not among them, or there is no other camera.

    Example:
        >>> view_slots(["gripperPOV", "corner", "corner2"], "gripperPOV")
        [['gripperPOV'], ['corner', 'corner2']]
    """
    if gripper_camera not in cameras:
        raise ValueError(f"gripper camera {gripper_camera!r} is not in the cache's cameras {cameras}")
    others = [c for c in cameras if c != gripper_camera]
    if not others:
        raise ValueError(f"the cache holds only {cameras}; the head needs a second view camera")
    return [[gripper_camera], others]


def fit_pca(tokens: dict[str, Any], slots: list[list[str]], k: int, sample_rows: int, seed: int,
            chunk_rows: int = 512) -> PCAProjection:
    """Exact PCA per view slot from the covariance of a seeded row sample (every token of each sampled row).

    Args:
        tokens: camera -> ``(R, T, D)`` token array (a memmap is read in chunks).
        slots: the cameras of each view slot (:func:`view_slots`).
        k: components kept per slot.
        sample_rows: rows sampled per camera.
        seed: seeds the sample.
        chunk_rows: rows read per step.

    Returns:
        The projection (each component's sign fixed: its largest entry positive).

    Raises:
        ValueError: the cameras' token dimensions differ, or ``k`` exceeds it.
    """
    dims = {a.shape[-1] for a in tokens.values()}
    if len(dims) != 1:
        raise ValueError(f"cameras have different token dims {dims}")
    d = dims.pop()
    if k > d:
        raise ValueError(f"k={k} exceeds the token dimension {d}")
    rng = np.random.default_rng(seed)
    means, comps, explained = [], [], []
    for cams in slots:
        s = np.zeros(d)
        ss = np.zeros((d, d))
        n = 0
        for cam in cams:
            arr = tokens[cam]
            rows = np.sort(rng.choice(len(arr), size=min(sample_rows, len(arr)), replace=False))
            for i in range(0, len(rows), chunk_rows):
                x = np.asarray(arr[rows[i : i + chunk_rows]], np.float64).reshape(-1, d)
                s += x.sum(0)
                ss += x.T @ x
                n += len(x)
        mean = s / n
        cov = ss / n - np.outer(mean, mean)
        val, vec = np.linalg.eigh(cov)
        order = np.argsort(val)[::-1]
        val, vec = val[order], vec[:, order]
        top = vec[:, :k].T.copy()
        top *= np.sign(top[np.arange(k), np.abs(top).argmax(1)])[:, None]  # a fixed sign per component
        means.append(mean)
        comps.append(top)
        explained.append(float(val[:k].sum() / max(val.sum(), 1e-300)))
    return PCAProjection(slots, np.stack(means), np.stack(comps), np.array(explained))


def compress(config: CompressConfig, progress: bool = True) -> Any:
    """Fit the PCA and write the compressed cache (same rows and layout, ``k``-dim tokens).

    Args:
        config: what to compress, and how.
        progress: show a progress bar.

    Returns:
        The compressed :class:`~rewarding_dino_gym.features.embed.FeatureCache`.

    Raises:
        ValueError: the source is already compressed, or its cameras do not give two view slots.
        OSError: the disk lacks room for the compressed tokens.
    """
    src = FeatureCache(config.features)
    if src.meta.get("compression"):
        raise ValueError(f"{src.root} is already compressed (k={src.meta['compression']['k']}); compress a full cache")
    slots = view_slots(src.cameras, config.gripper_camera or RenderSpec(**src.meta["render"]).gripper_camera)
    pca = fit_pca(src.tokens, slots, config.k, config.sample_rows, config.seed, config.chunk_rows)
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    shape = (len(src.rows), int(src.meta["tokens"]), config.k)
    check_disk(out, [out / f"tokens_{c}.npy" for c in src.cameras], shape, progress)
    meta = {**src.meta, "dim": config.k, "dataset": src.meta["dataset"],
            "compression": {"method": "pca", "k": config.k, "full_dim": pca.full_dim, "slots": slots,
                            "explained_variance": [round(float(e), 6) for e in pca.explained],
                            "source": run_relative(src.root, out), "sample_rows": config.sample_rows,
                            "seed": config.seed}}
    (out / CACHE_NAME).write_text(json.dumps(meta, indent=1) + "\n")
    np.save(out / "rows.npy", src.rows)
    pca.save(out / PCA_NAME)
    bar = tqdm(total=len(src.rows) * len(src.cameras), unit="row", desc="compress", disable=not progress)
    for cam in src.cameras:
        dst = open_tokens(out / f"tokens_{cam}.npy", shape)
        for i in range(0, len(src.rows), config.chunk_rows):
            part = src.tokens[cam][i : i + config.chunk_rows]
            dst[i : i + len(part)] = pca.project(part, cam).astype(np.float16)
            bar.update(len(part))
        dst.flush()
    bar.close()
    save_atomic(out / "done.npy", np.ones(1, bool))  # written last: an interrupted run is an incomplete cache
    return FeatureCache(out)


@dataclass
class TrainingHead:
    """The head a training run updates and the head it ships, in one object.

    On a full cache they are the same head. On a PCA-compressed cache training updates a ``k``-dim head (its
    ``head_config`` has ``token_dim = k``) and ships it folded with ``projection`` into a full-token head
    (:func:`fold_into_head`), so a saved model always consumes full tokens.

    Attributes:
        head: the head training updates.
        projection: the cache's PCA; None on a full cache.
    """

    head: RewardHead
    projection: PCAProjection | None = None

    @property
    def compressed(self) -> bool:
        """Whether training runs on a PCA-compressed cache."""
        return self.projection is not None

    def deployable(self) -> Any:
        """The full-token head to save and ship.

        Returns:
            ``head`` itself, or it folded with ``projection``.
        """
        return self.head if self.projection is None else fold_into_head(self.head, self.projection)


def fold_into_head(head: Any, pca: PCAProjection) -> Any:
    """The head trained on ``k``-dim PCA tokens as a head on full ``D``-dim tokens computing the same scores.

    ``W z + b`` with ``z = P (x - mu)`` is ``(W P) x + (b - W P mu)``; the fold is computed in float64.

    Args:
        head: a :class:`~rewarding_dino_gym.model.head.RewardHead` on ``k``-dim tokens.
        pca: the projection its tokens were made with.

    Returns:
        A new head on full tokens (same device and train/eval mode as ``head``).

    Raises:
        ValueError: the head's views or token dimension do not match the PCA.

    Example:
        >>> tokens = {c: np.random.default_rng(i).normal(size=(6, 4, 16)) for i, c in enumerate(["g", "c"])}
        >>> pca = fit_pca(tokens, [["g"], ["c"]], k=3, sample_rows=6, seed=0)
        >>> small = RewardHead(HeadConfig(num_views=2, num_tokens=4, token_dim=3, goal_dim=5, hidden=(8, 4),
        ...                                   film_layers=1))
        >>> full, goal = fold_into_head(small, pca), torch.randn(5)
        >>> z = torch.from_numpy(np.stack([pca.project(tokens["g"], "g"), pca.project(tokens["c"], "c")], 1))
        >>> x = torch.from_numpy(np.stack([tokens["g"], tokens["c"]], 1))
        >>> torch.allclose(small(z.float(), goal), full(x.float(), goal), atol=1e-4)
        True
    """
    c = head.config
    if c.token_dim != pca.k or c.num_views != len(pca.slots):
        raise ValueError(f"head takes {c.num_views} views of {c.token_dim}-dim tokens; the PCA has "
                         f"{len(pca.slots)} slots of k={pca.k}")
    full = RewardHead(HeadConfig(**{**c.to_dict(), "token_dim": pca.full_dim}))
    state = {name: t.detach().clone() for name, t in head.state_dict().items()}
    for v in range(c.num_views):
        w = state[f"proj.{v}.weight"][..., 0].double()  # (K, k)
        p = torch.from_numpy(pca.components[v])  # (k, D)
        wp = w @ p
        state[f"proj.{v}.weight"] = wp[..., None].to(head.proj[v].weight.dtype)
        bias = state[f"proj.{v}.bias"].double() - wp @ torch.from_numpy(pca.mean[v])
        state[f"proj.{v}.bias"] = bias.to(head.proj[v].bias.dtype)
    full.load_state_dict(state)
    return full.to(head.proj[0].weight.device).train(head.training)


def cache_projection(cache: Any) -> PCAProjection | None:
    """The PCA of a compressed cache.

    Args:
        cache: a :class:`~rewarding_dino_gym.features.embed.FeatureCache`.

    Returns:
        Its projection; None for a full cache.
    """
    if not cache.meta.get("compression"):
        return None
    return PCAProjection.load(Path(cache.root) / PCA_NAME)

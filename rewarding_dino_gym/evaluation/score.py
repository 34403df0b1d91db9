"""``rdino score``: score recorded trajectories offline (sim-to-real, dataset analysis, policy evaluation).

Input views, one per camera in the model's order: folders of frames (png/jpg, sorted by name), video files
(anything imageio reads: GIF always, MP4 with an ffmpeg plugin), or one ``.npz`` holding one ``(N, H, W, 3)``
uint8 array per camera (keys = camera names, or ``view0``, ``view1``...). Frames at any resolution are
centre-cropped to a square and resized to the model's size. Output: a CSV of per-frame scores and a PNG curve.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np
from PIL import Image

from rewarding_dino_gym.common.plotting import subplots
from rewarding_dino_gym.model.precision import Precision
from rewarding_dino_gym.model.reward_model import RewardModel

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".webp"}


@dataclass
class ScoreConfig:
    """What ``rdino score`` scores.

    Attributes:
        model: the head: a model directory, a shipped head's name (``rdino heads list``) or a hub repo pushed by
            ``rdino heads push``.
        prompt: the goal text, e.g. "open the drawer".
        views: one folder of images or one video per camera view (the model's camera order), or a single .npz.
        out: the CSV of scores; the reward-curve PNG goes beside it.
        batch_size: frames per encoder pass.
        precision: the encoder's (``auto``: :func:`~.precision.resolve_encoder_numerics`: int8 for the
            surrogate on a CPU with the fast extra and no AMX, else bf16 where native, else fp32), ``bf16``,
            ``fp32`` or ``int8``.

    Raises:
        ValueError: an empty prompt.
    """

    model: Path
    prompt: str
    views: list[Path]
    out: Path = Path("scores.csv")
    batch_size: int = 32
    precision: Precision = "auto"

    def __post_init__(self) -> None:
        self.model, self.out = Path(self.model), Path(self.out)
        self.views = [Path(v) for v in self.views]
        if not self.prompt or not self.prompt.strip():
            raise ValueError("prompt must be a non-empty string describing the goal, e.g. 'open the drawer'")


def to_model_size(frames: np.ndarray, size: int) -> np.ndarray:
    """Centre-crop each frame to a square and resize it to ``size`` (bilinear).

    Args:
        frames: uint8 ``(N, H, W, 3)``.
        size: the model's image side.

    Returns:
        uint8 ``(N, size, size, 3)`` (``frames`` itself when already that size).

    Example:
        >>> to_model_size(np.zeros((2, 48, 64, 3), np.uint8), 32).shape
        (2, 32, 32, 3)
    """
    n, h, w = frames.shape[:3]
    if (h, w) == (size, size):
        return frames
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    out = np.empty((n, size, size, 3), np.uint8)
    for i, f in enumerate(frames[:, top : top + side, left : left + side]):
        out[i] = np.asarray(Image.fromarray(f).resize((size, size), Image.BILINEAR))
    return out


def _rgb(img: np.ndarray, where: str) -> np.ndarray:
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=-1)
    if img.ndim != 3 or img.shape[-1] not in (3, 4):
        raise ValueError(f"{where}: expected an RGB image, got shape {img.shape}")
    return np.ascontiguousarray(img[..., :3]).astype(np.uint8)


def load_view(path: Path) -> np.ndarray:
    """The frames of one view: a folder of images (sorted by name) or a video file.

    Args:
        path: the folder or file.

    Returns:
        uint8 ``(N, H, W, 3)`` (grey and RGBA frames made RGB).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: an empty folder, an unreadable frame or video, or frames of different sizes.
    """
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise ValueError(f"{path} holds no frames ({', '.join(sorted(IMAGE_SUFFIXES))})")
        frames = []
        for f in files:
            try:
                frames.append(_rgb(np.asarray(Image.open(f).convert("RGB")), str(f)))
            except OSError as e:
                raise ValueError(f"cannot read frame {f}: {e}") from e
        if len({fr.shape for fr in frames}) > 1:
            raise ValueError(f"frames in {path} differ in size; all frames of one view must share a size")
        return np.stack(frames)
    if not path.is_file():
        raise FileNotFoundError(f"view {path} does not exist (expected a folder of frames or a video file)")

    try:
        video = iio.imread(path, index=None)
    except Exception as e:  # imageio raises plugin-specific errors
        raise ValueError(f"cannot read video {path}: {e}. GIFs always work; MP4 needs `pip install imageio[ffmpeg]`, "
                         "or pass a folder of frames") from e
    if video.ndim == 3:  # a single image
        video = video[None]
    return np.stack([_rgb(f, str(path)) for f in video])


def load_views(paths: Sequence[Path], cameras: Sequence[str]) -> list[np.ndarray]:
    """Every view of a recorded trajectory, one per camera in the model's order.

    Args:
        paths: one folder or video per camera, or a single ``.npz`` (arrays named by camera, or ``view0``...).
        cameras: the model's cameras.

    Returns:
        One uint8 ``(N, H, W, 3)`` array per camera, all with the same N.

    Raises:
        ValueError: the wrong number of views, different frame counts, or arrays that are not uint8 RGB.
        FileNotFoundError: a view does not exist.
    """
    if len(paths) == 1 and paths[0].suffix == ".npz":
        with np.load(paths[0]) as z:
            keys = [c for c in cameras if c in z.files] or [f"view{i}" for i in range(len(cameras)) if f"view{i}" in z]
            if len(keys) != len(cameras):
                raise ValueError(f"{paths[0]} must hold one array per view named {list(cameras)} or view0..view"
                                 f"{len(cameras) - 1}; it has {z.files}")
            views = [np.asarray(z[k]) for k in keys]
    else:
        if len(paths) != len(cameras):
            raise ValueError(f"the model takes {len(cameras)} views ({list(cameras)}), got {len(paths)} paths")
        views = [load_view(p) for p in paths]
    counts = [len(v) for v in views]
    if len(set(counts)) > 1:
        raise ValueError(f"views have different frame counts {counts}; every view needs one frame per step")
    for cam, v in zip(cameras, views):
        if v.dtype != np.uint8 or v.ndim != 4 or v.shape[-1] != 3:
            raise ValueError(f"view {cam!r} must be uint8 (N, H, W, 3), got {v.dtype} {v.shape}")
    return views


def score_trajectory(config: ScoreConfig, model: Any | None = None) -> np.ndarray:
    """Score every frame; write the CSV (``frame,score``) and the reward curve (``out`` as ``.png``).

    Args:
        config: what to score.
        model: the model to score with; None: ``config.model`` is loaded.

    Returns:
        The scores ``(N,)``.

    Raises:
        ValueError: the views do not fit the model (:func:`load_views`).
        FileNotFoundError: a view does not exist.

    Example:
        >>> import tempfile
        >>> from rewarding_dino_gym.hub.load import load_head
        >>> head = "rdino-surrogate-v2-s16d4-64m02-24task"
        >>> views = Path(tempfile.mkdtemp()) / "views.npz"
        >>> frames = np.random.default_rng(0).integers(0, 255, (3, 80, 80, 3), dtype=np.uint8)
        >>> np.savez(views, view0=frames, view1=frames)
        >>> config = ScoreConfig(model=head, prompt="open the drawer", views=[views], out=views.with_name("s.csv"))
        >>> score_trajectory(config, load_head(head)).shape, config.out.with_suffix(".png").is_file()
        ((3,), True)
    """

    if model is None:
        model = RewardModel.from_pretrained(config.model)
        # the one rule (precision.resolve_encoder_numerics): auto may pick int8 or bf16 on this CPU
        model.image_encoder.precision = config.precision
    cams = model.config.render.cameras
    views = [to_model_size(v, model.config.image_size) for v in load_views(config.views, cams)]
    scores = model.score(views, config.prompt, batch_size=config.batch_size)
    config.out.parent.mkdir(parents=True, exist_ok=True)
    with open(config.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "score"])
        w.writerows((i, f"{s:.6f}") for i, s in enumerate(scores))
    _plot(scores, config, model.surrogate)
    return scores


def _plot(scores: np.ndarray, config: ScoreConfig, surrogate: bool) -> Path:
    fig, ax = subplots(figsize=(8, 3.5))
    ax.plot(scores, color="tab:orange", lw=2)
    ax.set_xlabel("frame")
    ax.set_ylabel("predicted reward (score)")
    ax.set_title(f"{config.prompt!r}" + (" — SURROGATE encoder" if surrogate else ""), fontsize=10)
    fig.tight_layout()
    path = config.out.with_suffix(".png")
    fig.savefig(path, dpi=100)
    return path

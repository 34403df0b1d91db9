"""On-disk dataset format, per-task reward normalisation, dedup binning, summaries and coverage plots.

Layout of a dataset directory::

    dataset.json                  # written first: format version, RenderSpec, collection config, planned chunks
    shards/<task>/<chunk>.npz     # one shard per (task, chunk of episodes); only complete shards carry this name
    shards/<task>/<chunk>.tmp.npz # a shard being written; removed and redone on resume
    index.npz                     # derived per-frame table over all shards (no images), rebuilt by build_index
    stats.json                    # derived per-task numbers: frames, kept after dedup, reward range

A shard (a compressed ``.npz``, deflate level 1) holds, for its T frames (each the state *after* an env step):
``img_<camera>`` uint8 (T, H, W, 3), ``reward`` float32, ``success`` bool, ``tcp`` float32 (T, 3), ``action``
float32 (T, A), ``state`` float32 (T, S), ``episode`` int32 (episode number within the task), ``step`` int32,
``policy`` int8 (trajectory kind: 0 random, 1 expert), ``acting`` int8 (which policy chose this action), and
per episode ``ep_cam_jitter`` float32 (E, 6) (gripper-camera offset: dx, dy, dz in m, rx, ry, rz in degrees).
A shard is written under its ``.tmp`` name and renamed when complete, so a killed run never leaves a shard
that looks complete.

Rewards are normalised per task by the task's reward variation in the dataset: ``(r - min) / (max - min)``.
Dedup (paper: eps_c = eps_r = 0.01) keeps one frame per bin of (TCP position / eps_c, normalised reward / eps_r).
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rewarding_dino_gym.common.plotting import subplots
from rewarding_dino_gym.common.trust import contained
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.tasks.catalogue import get_task
from rewarding_dino_gym.tasks.spec import TaskSpec

FORMAT_VERSION = 1
POLICY_KINDS = ("random", "expert", "policy")  # the "policy" column: 0, 1, 2 (saved policies)
META_NAME, INDEX_NAME, STATS_NAME = "dataset.json", "index.npz", "stats.json"
SCALAR_KEYS = ("reward", "success", "tcp", "episode", "step", "policy", "acting")


def run_relative(path: str | os.PathLike, start: str | os.PathLike) -> str:
    """``path`` relative to ``start`` (POSIX separators): what artifacts record instead of absolute paths, so a
    shipped file names nothing of the machine that made it.

    Args:
        path: the path to record.
        start: the artefact's folder.

    Returns:
        The relative path (``..`` where it lies outside ``start``).

    Example:
        >>> run_relative("runs/a/data", "runs/b")
        '../a/data'
    """
    rel = os.path.relpath(Path(path).resolve(), Path(start).resolve())
    return Path(rel).as_posix()


def shard_path(root: Path, task: str, chunk: int, tmp: bool = False) -> Path:
    """Where a shard lives.

    Args:
        root: the dataset directory.
        task: the shard's task.
        chunk: its chunk number.
        tmp: the name it is written under before it is complete.

    Returns:
        ``root/shards/<task>/<chunk>.npz`` (``.tmp.npz``).

    Example:
        >>> shard_path(Path("data"), "drawer-open-v3", 3).as_posix()
        'data/shards/drawer-open-v3/00003.npz'
    """
    return Path(root) / "shards" / task / (f"{chunk:05d}.tmp.npz" if tmp else f"{chunk:05d}.npz")


def write_npz(path: Path, arrays: dict[str, np.ndarray], compresslevel: int | None = 1) -> None:
    """An ``.npz`` whose bytes depend only on the arrays: fixed member timestamps (``np.savez`` stamps the time of
    writing), so a dataset collected on Ray, in other processes or another day is byte-identical.

    Args:
        path: the file to write.
        arrays: member name -> array (no object arrays).
        compresslevel: deflate level (1: ~3x faster than ``np.savez_compressed``'s fixed default); None: stored.
    """
    with zipfile.ZipFile(path, "w") as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_STORED if compresslevel is None else zipfile.ZIP_DEFLATED
            # what ZipFile.open(name) sets from the archive's level: `compress_level` from Python 3.13 on
            setattr(info, "compress_level" if hasattr(info, "compress_level") else "_compresslevel", compresslevel)
            info.external_attr = 0o600 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)


def write_shard(root: Path, task: str, chunk: int, arrays: dict[str, np.ndarray]) -> Path:
    """Write a shard atomically: to the ``.tmp`` name, then rename (a crash leaves no complete-looking shard).

    Args:
        root: the dataset directory.
        task: the shard's task.
        chunk: its chunk number.
        arrays: its arrays (the module doc lists them).

    Returns:
        The complete shard's path.
    """
    final, tmp = shard_path(root, task, chunk), shard_path(root, task, chunk, tmp=True)
    final.parent.mkdir(parents=True, exist_ok=True)
    write_npz(tmp, arrays)
    tmp.replace(final)
    return final


def dedup_mask(tcp: np.ndarray, reward_norm: np.ndarray, eps_c: float = 0.01, eps_r: float = 0.01,
               seed: int = 0) -> np.ndarray:
    """Boolean mask keeping one (seeded random) sample per bin of TCP position and normalised reward.

    Args:
        tcp: ``(N, 3)`` TCP positions (m).
        reward_norm: ``(N,)`` normalised rewards.
        eps_c: the TCP bin size (m).
        eps_r: the reward bin size.
        seed: picks which sample of a bin is kept.

    Returns:
        ``(N,)`` bool, True for the kept samples.

    Example:
        >>> tcp = np.array([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [0.5, 0.0, 0.0]])
        >>> dedup_mask(tcp, np.zeros(3)).sum()  # the first two share a bin
        np.int64(2)
    """
    if len(tcp) == 0:
        return np.zeros(0, bool)
    keys = np.concatenate([np.floor(tcp / eps_c), np.floor(reward_norm / eps_r)[:, None]], axis=1).astype(np.int64)
    order = np.random.default_rng(seed).permutation(len(keys))
    _, first = np.unique(keys[order], axis=0, return_index=True)
    keep = np.zeros(len(keys), bool)
    keep[order[first]] = True
    return keep


@dataclass
class ShardInfo:
    """One complete shard, as ``stats.json`` lists it.

    Attributes:
        task: its task.
        chunk: its chunk number.
        path: its file.
        num_frames: its frames.
    """

    task: str
    chunk: int
    path: Path
    num_frames: int


class Dataset:
    """Read access to a collected dataset: metadata, the per-frame index, and images per shard.

    Args:
        root: the dataset directory (its index is built if missing).
        trust_remote_code: let the task specs it records resolve code outside this package
            (:mod:`rewarding_dino_gym.common.trust`).

    Raises:
        FileNotFoundError: ``root`` has no ``dataset.json``.
        ValueError: ``stats.json`` names a shard outside ``root``.

    Example:
        >>> import tempfile
        >>> from rewarding_dino_gym.collect.collector import CollectConfig, collect
        >>> from rewarding_dino_gym.rendering.spec import RenderSpec
        >>> root = Path(tempfile.mkdtemp()) / "data"
        >>> _ = collect(CollectConfig(out=root, random_episodes=1, expert_episodes=0, max_steps=4,
        ...                           render=RenderSpec(width=32, height=32)), progress=False)
        >>> ds = Dataset(root)
        >>> ds.num_frames, ds.tasks, ds.cameras
        (4, ['drawer-open-v3'], ('gripperPOV', 'corner'))
        >>> ds.frame_images(ds.task_rows("drawer-open-v3"), "corner").shape
        (4, 32, 32, 3)
    """

    def __init__(self, root: str | Path, trust_remote_code: bool = False) -> None:
        self.root = Path(root)
        self.trust_remote_code = trust_remote_code  # whether the recorded task specs' code may resolve (trust.py)
        meta_path = self.root / META_NAME
        if not meta_path.is_file():
            raise FileNotFoundError(f"{self.root} is not a dataset: no {META_NAME} (make one with `rdino collect`)")
        self.meta: dict[str, Any] = json.loads(meta_path.read_text())
        self.render = RenderSpec(**self.meta["render"])
        if not (self.root / INDEX_NAME).is_file():
            build_index(self.root)
        with np.load(self.root / INDEX_NAME, allow_pickle=False) as z:
            self.index = {k: z[k] for k in z.files}
        self.tasks: list[str] = list(self.meta["tasks"])
        self.shards = [ShardInfo(str(t), int(c), contained(self.root, p, f"{STATS_NAME} shard path"), int(n))
                       for t, c, p, n in json.loads((self.root / STATS_NAME).read_text())["shards"]]

    @property
    def cameras(self) -> tuple[str, ...]:
        """The dataset's cameras, in view order."""
        return self.render.cameras

    def task_spec(self, task: str) -> TaskSpec:
        """The spec ``task`` was collected with: recorded in ``dataset.json`` for a user's own task, else the
        catalogue's (:func:`~rewarding_dino_gym.tasks.catalogue.get_task`).

        Args:
            task: one of the dataset's tasks.

        Returns:
            The spec (a recorded one carries the dataset as its origin: it resolves only this package's code
            unless ``trust_remote_code``).
        """
        recorded = self.meta.get("task_specs", {})
        if task not in recorded:
            return get_task(task)
        origin = f"the dataset {str(self.root)!r} ({META_NAME}, task_specs)"
        return TaskSpec.from_record(recorded[task], origin, self.trust_remote_code)

    @property
    def num_frames(self) -> int:
        """Frames of all complete shards."""
        return len(self.index["reward"])

    def load_images(self, shard_id: int, camera: str) -> np.ndarray:
        """One shard's frames of one camera.

        Args:
            shard_id: the shard's position in ``shards``.
            camera: one of ``cameras``.

        Returns:
            uint8 ``(T, H, W, 3)``.

        Raises:
            ValueError: an unknown camera.
        """
        if camera not in self.cameras:
            raise ValueError(f"camera {camera!r} not in this dataset; it has {list(self.cameras)}")
        with np.load(self.shards[shard_id].path, allow_pickle=False) as z:
            return z[f"img_{camera}"]

    def frame_images(self, rows: np.ndarray, camera: str) -> np.ndarray:
        """The images of index rows (any order), loading each shard once.

        Args:
            rows: rows of ``index``.
            camera: one of ``cameras``.

        Returns:
            uint8 ``(len(rows), H, W, 3)``, in the rows' order.
        """
        rows = np.asarray(rows)
        out = np.empty((len(rows), self.render.height, self.render.width, 3), np.uint8)
        shard, frame = self.index["shard"][rows], self.index["frame"][rows]
        for s in np.unique(shard):
            sel = shard == s
            out[sel] = self.load_images(int(s), camera)[frame[sel]]
        return out

    def task_rows(self, task: str, kept_only: bool = False) -> np.ndarray:
        """The index rows of one task.

        Args:
            task: one of ``tasks``.
            kept_only: only the rows dedup kept.

        Returns:
            The rows, increasing.
        """
        sel = self.index["task"] == self.tasks.index(task)
        if kept_only:
            sel &= self.index["kept"]
        return np.flatnonzero(sel)


def complete_shards(root: Path) -> list[tuple[str, int, Path]]:
    """The complete shards of a dataset directory (``.tmp.npz`` ones left out).

    Args:
        root: the dataset directory.

    Returns:
        ``(task, chunk, path)`` of each, sorted by path.
    """
    out = []
    for p in sorted((Path(root) / "shards").glob("*/*.npz")):
        if not p.name.endswith(".tmp.npz"):
            out.append((p.parent.name, int(p.name.split(".")[0]), p))
    return out


def build_index(root: str | Path) -> dict[str, Any]:
    """(Re)build index.npz and stats.json from the complete shards: normalised rewards, dedup, per-task numbers.

    Args:
        root: the dataset directory.

    Returns:
        The stats, as ``stats.json`` holds them (``tasks``: per task frames, kept, reward range, episodes, expert
        success rate; ``frames``; ``kept``; ``shards``).
    """
    root = Path(root)
    meta = json.loads((root / META_NAME).read_text())
    tasks = list(meta["tasks"])
    eps_c, eps_r = float(meta.get("eps_c", 0.01)), float(meta.get("eps_r", 0.01))
    cols: dict[str, list[np.ndarray]] = {k: [] for k in (*SCALAR_KEYS, "task", "shard", "frame", "traj")}
    shards, traj_ids = [], {}
    for sid, (task, chunk, path) in enumerate(s for s in complete_shards(root) if s[0] in tasks):
        with np.load(path, allow_pickle=False) as z:
            part = {k: z[k] for k in SCALAR_KEYS}
        n = len(part["reward"])
        shards.append([task, chunk, str(path.relative_to(root)), n])
        for k in SCALAR_KEYS:
            cols[k].append(part[k])
        cols["task"].append(np.full(n, tasks.index(task), np.int16))
        cols["shard"].append(np.full(n, sid, np.int32))
        cols["frame"].append(np.arange(n, dtype=np.int32))
        cols["traj"].append(np.array([traj_ids.setdefault((task, int(e)), len(traj_ids)) for e in part["episode"]],
                                     np.int32))
    index = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in cols.items()}
    n = len(index["reward"])
    index["reward_norm"] = np.zeros(n, np.float32)
    index["kept"] = np.zeros(n, bool)
    per_task = {}
    for ti, task in enumerate(tasks):
        sel = np.flatnonzero(index["task"] == ti) if n else np.zeros(0, int)
        if len(sel) == 0:
            continue
        r = index["reward"][sel].astype(np.float64)
        lo, hi = float(r.min()), float(r.max())
        norm = (r - lo) / (hi - lo) if hi > lo else np.zeros_like(r)
        index["reward_norm"][sel] = norm
        keep = dedup_mask(index["tcp"][sel].astype(np.float64), norm, eps_c, eps_r, seed=int(meta.get("seed", 0)) + ti)
        index["kept"][sel] = keep
        pol = index["policy"][sel]
        episodes = {k: len(np.unique(index["traj"][sel][pol == i])) for i, k in enumerate(POLICY_KINDS)}
        if not episodes["policy"]:
            del episodes["policy"]  # datasets without saved-policy episodes keep their stats' bytes
        per_task[task] = {"frames": len(sel), "kept": int(keep.sum()), "kept_fraction": float(keep.mean()),
                          "reward_min": lo, "reward_max": hi, "episodes": episodes,
                          "expert_success_rate": _success_rate(index, sel, pol),
                          **({"policy_success_rate": _success_rate(index, sel, pol, kind=2)} if "policy" in episodes
                             else {})}
    tmp = root / "index.tmp.npz"
    write_npz(tmp, index, compresslevel=None)
    tmp.replace(root / INDEX_NAME)
    stats = {"tasks": per_task, "frames": n, "kept": int(index["kept"].sum()), "shards": shards}
    (root / STATS_NAME).write_text(json.dumps(stats, indent=1) + "\n")
    return stats


def _success_rate(index: dict[str, np.ndarray], sel: np.ndarray, pol: np.ndarray, kind: int = 1) -> float | None:
    """The share of ``kind``'s episodes (1 expert, 2 saved policy) that succeed at some step."""
    trajs = index["traj"][sel][pol == kind]
    if len(trajs) == 0:
        return None
    succ = index["success"][sel][pol == kind]
    return float(np.mean([succ[trajs == t].any() for t in np.unique(trajs)]))


def summary_text(root: str | Path) -> str:
    """What ``rdino data`` prints: the dataset's render, frames and dedup, and a row per task.

    Args:
        root: the dataset directory.

    Returns:
        The text.
    """
    ds = Dataset(root)
    stats = json.loads((ds.root / STATS_NAME).read_text())
    r = ds.render
    lines = [f"dataset {ds.root}: {stats['frames']} frames, {stats['kept']} kept after dedup "
             f"({stats['kept'] / max(stats['frames'], 1):.1%}), cameras {list(r.cameras)} at {r.width}x{r.height}"
             f"{' fast' if r.fast else ''}{'' if r.mesh_keep == 1 else f', meshes at {r.mesh_keep:g}'}, "
             f"gripper jitter +-{r.jitter_pos} m / +-{r.jitter_rot_deg} deg",
             f"{'task':28s} {'frames':>7s} {'kept':>6s} {'kept%':>6s} {'rand':>5s} {'exp':>4s} {'exp succ':>8s} "
             f"{'r min':>6s} {'r max':>6s}"]
    for task, s in stats["tasks"].items():
        succ = "-" if s["expert_success_rate"] is None else f"{s['expert_success_rate']:.0%}"
        pol = (f"  + {s['episodes']['policy']} saved-policy episodes ({s['policy_success_rate']:.0%} succeed)"
               if "policy" in s["episodes"] else "")
        lines.append(f"{task:28s} {s['frames']:7d} {s['kept']:6d} {s['kept_fraction']:6.1%} "
                     f"{s['episodes']['random']:5d} {s['episodes']['expert']:4d} {succ:>8s} "
                     f"{s['reward_min']:6.2f} {s['reward_max']:6.2f}{pol}")
    return "\n".join(lines)


def coverage_plots(root: str | Path, out_dir: str | Path) -> list[Path]:
    """Per task: TCP positions after binning (three projections, coloured by reward) and the reward histogram.

    Args:
        root: the dataset directory.
        out_dir: where the PNGs go (made if missing).

    Returns:
        The figures written, ``coverage_<task>.png`` each.
    """
    ds = Dataset(root)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for task in ds.tasks:
        rows = ds.task_rows(task, kept_only=True)
        if len(rows) == 0:
            continue
        tcp, rn = ds.index["tcp"][rows], ds.index["reward_norm"][rows]
        all_rn = ds.index["reward_norm"][ds.task_rows(task)]
        fig, axes = subplots(1, 4, figsize=(17, 4))
        for ax, (a, b) in zip(axes[:3], ((0, 1), (0, 2), (1, 2))):
            sc = ax.scatter(tcp[:, a], tcp[:, b], c=rn, s=4, cmap="viridis", vmin=0, vmax=1)
            ax.set_xlabel("xyz"[a] + " (m)")
            ax.set_ylabel("xyz"[b] + " (m)")
            ax.set_aspect("equal", adjustable="datalim")
        fig.colorbar(sc, ax=axes[2], label="normalised reward")
        axes[3].hist(all_rn, bins=50, alpha=0.5, label=f"all ({len(all_rn)})")
        axes[3].hist(rn, bins=50, alpha=0.7, label=f"kept ({len(rn)})")
        axes[3].set_xlabel("normalised reward")
        axes[3].set_ylabel("frames")
        axes[3].legend()
        fig.suptitle(f"{task}: TCP positions after binning and reward distribution")
        fig.tight_layout()
        path = out_dir / f"coverage_{task}.png"
        fig.savefig(path, dpi=90)
        paths.append(path)
    return paths

"""``rdino collect``: trajectories of any task (Meta-World, pick-cube, a user's own env given by a
:class:`~rewarding_dino_gym.tasks.spec.TaskSpec`) from random and expert policies, and from saved policies
(:mod:`.policies`: the states a learning policy visits), rendered from cameras.

Collection is split into chunks of episodes, one shard each. A chunk's content depends only on (seed, task,
chunk number): its env, policy and camera-jitter RNGs are seeded from those, so a killed run resumes by redoing
exactly the chunks without a complete shard and the result equals an uninterrupted run.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rewarding_dino_gym.collect.behaviour import ExpertSwitchPolicy, RandomRepeatPolicy  # noqa: F401  (re-exported)
from rewarding_dino_gym.collect.dataset import (
    FORMAT_VERSION,
    META_NAME,
    build_index,
    complete_shards,
    write_shard,
)
from rewarding_dino_gym.collect.policies import PolicySource, parse_policies
from rewarding_dino_gym.common.defaults import DEFAULT_MAX_STEPS, DEFAULT_TASK
from rewarding_dino_gym.common.ray_jobs import ray_imap_unordered
from rewarding_dino_gym.rendering.headless_gl import use_headless_gl
from rewarding_dino_gym.rendering.renderer import (
    PAPER_CAMERAS,
    MultiViewRenderer,
    RenderSpec,
    release_renderers,
)
from rewarding_dino_gym.tasks.catalogue import catalogue, get_task, is_builtin, training_tasks
from rewarding_dino_gym.tasks.factory import expert_policy
from rewarding_dino_gym.tasks.spec import TaskSpec

use_headless_gl()


# ------------------------------------------------------------------------------------------------- policies
# ------------------------------------------------------------------------------------------------- config
@dataclass
class CollectConfig:
    """What ``rdino collect`` collects.

    Attributes:
        out: dataset directory (re-run the same command to resume).
        tasks: Meta-World v3 task names and/or ``pick-cube``, tasks registered in this process
            (:func:`~.registration.register_task`), or ``paper`` (the paper's 25 training tasks and the held-out
            drawer-close).
        task_files: task files (JSON :class:`~.spec.TaskSpec`, a user's own env); their tasks are collected
            after ``tasks``, and their specs recorded in ``dataset.json``. A task's views (``cameras`` ...) replace
            the render's; all tasks of one dataset must agree on them.
        random_episodes / expert_episodes: per task.
        policies: saved policies to collect from, ``TASK=REF`` (REF: an SB3 checkpoint ``path.zip`` or
            ``sb3:<ALGO>:path.zip``, or ``module:callable``; several per task take turns), see :mod:`.policies`.
        policy_episodes: per task that has ``policies`` (tasks without collect none), from its policies, switching
            to random actions while the task is solved (as the experts do); recorded as policy kind ``policy``
            (2), after the random and expert episodes.
        max_steps: episode length cap (Meta-World truncates at 500).
        render: cameras, resolution, fast mode and gripper-camera jitter bounds.
        action_repeat: random-policy repeat n; None takes each task's value from the catalogue.
        episodes_per_chunk: episodes per shard (the resume granularity).
        seed: the dataset seed; every chunk's RNGs derive from it.
        workers: parallel worker processes (1 = in this process).
        ray / ray_address: run the chunks as Ray tasks instead (``ray_address`` None: a local cluster; see
            :mod:`.ray_jobs`); the shards' bytes equal a local run's.
        eps_c / eps_r: dedup bin sizes for TCP position (m) and normalised reward.
        specs: every task's :class:`~.spec.TaskSpec`, resolved from ``tasks`` and ``task_files`` (no flag:
            given here, e.g. to worker processes, they are used as they are).

    Raises:
        ValueError: no tasks, nothing to collect, a negative episode count, ``max_steps``, ``episodes_per_chunk``
            or ``workers`` below 1, tasks whose views differ, or malformed ``policies``.

    Example:
        >>> config = CollectConfig(out="data/doc", random_episodes=1, expert_episodes=1, episodes_per_chunk=1)
        >>> config.num_chunks(), config.episode_kind(0), config.episode_kind(1), config.repeat_for("drawer-open-v3")
        (2, 0, 1, 10)
    """

    out: Path
    tasks: list[str] = field(default_factory=lambda: [DEFAULT_TASK])
    task_files: list[Path] = field(default_factory=list)
    random_episodes: int = 2
    expert_episodes: int = 2
    policies: list[str] = field(default_factory=list)
    policy_episodes: int = 0
    max_steps: int = DEFAULT_MAX_STEPS
    render: RenderSpec = field(default_factory=lambda: RenderSpec(
        cameras=PAPER_CAMERAS, jitter_pos=0.01, jitter_rot_deg=3.0))
    action_repeat: int | None = None
    episodes_per_chunk: int = 2
    seed: int = 0
    workers: int = 1
    ray: bool = False
    ray_address: str | None = None
    eps_c: float = 0.01
    eps_r: float = 0.01
    specs: dict[str, TaskSpec] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if list(self.tasks) == ["paper"]:
            self.tasks = training_tasks() + [t for t in catalogue() if t not in training_tasks()]
        if isinstance(self.render, dict):
            self.render = RenderSpec(**self.render)
        self.task_files = [Path(p) for p in self.task_files]
        file_specs = [TaskSpec.from_file(p) for p in self.task_files]
        if self.task_files and self.tasks == [DEFAULT_TASK] and not any(s.name == DEFAULT_TASK for s in file_specs):
            self.tasks = []  # the field's default stands for "nothing else" when task files are given
        self.tasks = list(dict.fromkeys([*self.tasks, *(s.name for s in file_specs)]))
        if not self.tasks:
            raise ValueError("no tasks given; pass e.g. --tasks drawer-open-v3 or --task-files my_task.json")
        given = {k: v if isinstance(v, TaskSpec) else TaskSpec.from_dict(v) for k, v in dict(self.specs).items()}
        given.update({s.name: s for s in file_specs})
        self.specs = {t: given[t] if t in given else get_task(t) for t in self.tasks}
        self.render = _task_views(self.render, list(self.specs.values()))
        for name in ("random_episodes", "expert_episodes", "policy_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.random_episodes + self.expert_episodes + self.policy_episodes == 0:
            raise ValueError("nothing to collect: random_episodes, expert_episodes and policy_episodes are all 0")
        self.policies = [str(p) for p in self.policies]
        self.policy_sources = parse_policies(self.policies, self.tasks, self.policy_episodes)
        if self.max_steps < 1 or self.episodes_per_chunk < 1 or self.workers < 1:
            raise ValueError("max_steps, episodes_per_chunk and workers must be >= 1")

    def spec(self, task: str) -> TaskSpec:
        """The spec ``task`` is collected with.

        Args:
            task: one of ``tasks``.

        Returns:
            Its spec.
        """
        return self.specs[task]

    def repeat_for(self, task: str) -> int:
        """The random policy's action repeat for ``task``.

        Args:
            task: one of ``tasks``.

        Returns:
            ``action_repeat``, or the task's own.
        """
        return self.action_repeat if self.action_repeat is not None else self.spec(task).action_repeat

    def episodes(self, task: str) -> int:
        """Episodes of ``task``: random, then expert, then (if it has policies) saved-policy ones.

        Args:
            task: one of ``tasks``.

        Returns:
            Their number.
        """
        return self.random_episodes + self.expert_episodes + (self.policy_episodes if task in self.policy_sources
                                                              else 0)

    def episode_kind(self, ep: int) -> int:
        """The kind of episode ``ep`` of a task.

        Args:
            ep: the episode number within the task.

        Returns:
            0 random, 1 expert, 2 policy (``dataset.POLICY_KINDS``).
        """
        return 0 if ep < self.random_episodes else 1 if ep < self.random_episodes + self.expert_episodes else 2

    def policy_for(self, task: str, ep: int) -> PolicySource:
        """The source policy episode ``ep`` of ``task`` rolls out (the task's sources take turns).

        Args:
            task: a task with policies.
            ep: a policy episode's number within the task.

        Returns:
            The source.
        """
        sources = self.policy_sources[task]
        return sources[(ep - self.random_episodes - self.expert_episodes) % len(sources)]

    def num_chunks(self, task: str | None = None) -> int:
        """Chunks of ``task``.

        Args:
            task: one of ``tasks``; None: the task with the most episodes.

        Returns:
            The number of chunks (shards).
        """
        n = max(self.episodes(t) for t in self.tasks) if task is None else self.episodes(task)
        return -(-n // self.episodes_per_chunk)

    def meta(self) -> dict[str, Any]:
        """What ``dataset.json`` records: a resumed run must have the same.

        Returns:
            The JSON-able settings (format version, tasks, render, episode counts, chunks, seeds, dedup bins; a
            user's own task specs and the saved policies when there are any).
        """
        return {"format_version": FORMAT_VERSION, "tasks": list(self.tasks), "render": self.render.to_dict(),
                "random_episodes": self.random_episodes, "expert_episodes": self.expert_episodes,
                "max_steps": self.max_steps, "episodes_per_chunk": self.episodes_per_chunk, "seed": self.seed,
                "action_repeat": {t: self.repeat_for(t) for t in self.tasks}, "eps_c": self.eps_c,
                "eps_r": self.eps_r, "num_chunks": self.num_chunks(),
                # a user's own tasks only, so datasets of catalogue tasks keep their bytes
                **({"task_specs": custom} if (custom := {t: self.spec(t).to_dict() for t in self.tasks
                                                         if not is_builtin(t)}) else {}),
                **(self._policy_meta() if self.policy_episodes else {})}

    def _policy_meta(self) -> dict[str, Any]:
        """Which policies (file, sha256) and which share of each task's episodes (only when any, so datasets
        without them keep their bytes)."""
        return {"policy_episodes": self.policy_episodes,
                "policy_fraction": {t: round(self.policy_episodes / self.episodes(t), 6) for t in self.policy_sources},
                "policies": {t: [s.record(self.out) for s in self.policy_sources[t]] for t in self.policy_sources}}


def _task_views(render: RenderSpec, specs: list[TaskSpec]) -> RenderSpec:
    """``render`` with the views the tasks fix (:meth:`~rewarding_dino_gym.tasks.spec.TaskSpec.render_overrides`);
    they must agree."""
    views = {s.name: s.render_overrides() for s in specs if s.render_overrides()}
    if not views:
        return render
    if len({json.dumps(v, sort_keys=True) for v in views.values()}) > 1:
        raise ValueError(f"the tasks' views differ ({views}); one dataset has one set of cameras: collect these "
                         "tasks into separate datasets, or give their task files the same cameras")
    return replace(render, **next(iter(views.values())))


def chunk_seed(seed: int, task: str, chunk: int) -> int:
    """The seed of one chunk's RNGs: a function of the dataset seed, the task and the chunk number only.

    Args:
        seed: the dataset seed.
        task: the task.
        chunk: the chunk number.

    Returns:
        A 32-bit seed.
    """
    return int(np.random.SeedSequence([seed, zlib.crc32(task.encode()), chunk]).generate_state(1)[0])


# ------------------------------------------------------------------------------------------------- episodes
def run_episode(env: Any, policy: Callable, renderer: MultiViewRenderer | None, max_steps: int,
                tcp_fn: Callable[[Any], np.ndarray]) -> dict[str, list]:
    """Roll one episode; record the state after every step (reward, success, TCP, action, state, images).

    Args:
        env: the task's env (reset here).
        policy: ``policy(obs, info) -> (action, acting)``, with a ``reset()``.
        renderer: renders each state; None: no images (``research/action_repeat_probe.py`` reads the labels
            alone).
        max_steps: the most steps (the episode also ends when the env ends it).
        tcp_fn: ``f(env) -> xyz``, the tool-centre point.

    Returns:
        One list per record: ``reward`` (the spec's label where it has one), ``success``, ``tcp``, ``action``,
        ``state``, ``acting``, ``images`` (each step's views).
    """
    rec: dict[str, list] = {k: [] for k in ("reward", "success", "tcp", "action", "state", "acting", "images")}
    obs, info = env.reset()
    policy.reset()
    for _ in range(max_steps):
        action, acting = policy(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        rec["reward"].append(float(info.get("rdino/label", reward)))  # the spec's label, if not the reward
        rec["success"].append(bool(info.get("success", False)))
        rec["tcp"].append(tcp_fn(env))
        rec["action"].append(np.asarray(action, np.float32))
        rec["state"].append(np.asarray(obs, np.float32))
        rec["acting"].append(acting)
        if renderer is not None:
            rec["images"].append(renderer.render(env))
        if terminated or truncated:
            break
    return rec


def collect_chunk(config: CollectConfig, task: str, chunk: int) -> int:
    """Collect one chunk of episodes of ``task`` and write its shard.

    Args:
        config: the collection.
        task: one of its tasks.
        chunk: the chunk number.

    Returns:
        The number of frames written.

    Raises:
        ValueError: the env lacks a camera of the render.
    """

    c = config
    spec = c.spec(task)
    rng = np.random.default_rng(chunk_seed(c.seed, task, chunk))
    env = spec.make_env(seed=int(rng.integers(2**31)))
    try:
        renderer = MultiViewRenderer(c.render)
        renderer.check_cameras(env)
        low, high = env.action_space.low, env.action_space.high
        episodes = range(chunk * c.episodes_per_chunk, min((chunk + 1) * c.episodes_per_chunk, c.episodes(task)))
        saved: dict[PolicySource, Any] = {}  # each saved policy loaded once per chunk
        cols: dict[str, list] = {k: [] for k in ("reward", "success", "tcp", "action", "state", "acting",
                                                "episode", "step", "policy", "ep_cam_jitter")}
        images: dict[str, list] = {cam: [] for cam in c.render.cameras}
        for ep in episodes:
            rand = RandomRepeatPolicy(low, high, c.repeat_for(task), rng)
            kind = c.episode_kind(ep)
            policy = rand if kind == 0 else ExpertSwitchPolicy(
                expert_policy(spec) if kind == 1 else _saved_policy(c.policy_for(task, ep), saved), rand, low, high)
            jitter = (renderer.jitter_gripper_camera(env, rng) if c.render.jitter_pos or c.render.jitter_rot_deg
                      else np.zeros(6, np.float32))
            rec = run_episode(env, policy, renderer, c.max_steps, spec.tcp_fn())
            n = len(rec["reward"])
            for k in ("reward", "success", "tcp", "action", "state", "acting"):
                cols[k].extend(rec[k])
            cols["episode"].extend([ep] * n)
            cols["step"].extend(range(n))
            cols["policy"].extend([kind] * n)
            cols["ep_cam_jitter"].append(jitter)
            for frames in rec["images"]:
                for cam, img in zip(c.render.cameras, frames):
                    images[cam].append(img)
    finally:
        env.close()
        release_renderers()  # the next chunk has a new MuJoCo model: free all renderers at once (rendering/renderer.py)
    dtypes = {"reward": np.float32, "success": bool, "tcp": np.float32, "action": np.float32, "state": np.float32,
              "acting": np.int8, "episode": np.int32, "step": np.int32, "policy": np.int8, "ep_cam_jitter": np.float32}
    arrays = {k: np.asarray(v, dtypes[k]) for k, v in cols.items()}
    arrays.update({f"img_{cam}": np.stack(v) for cam, v in images.items()})
    write_shard(c.out, task, chunk, arrays)
    return len(arrays["reward"])


def _saved_policy(src: PolicySource, loaded: dict[PolicySource, Any]) -> Any:
    if src not in loaded:
        loaded[src] = src.load()
    return loaded[src]


def _worker(job: tuple[dict, str, int]) -> tuple[str, int, int]:
    cfg_dict, task, chunk = job  # the specs travel by value: a task registered in the parent is unknown here
    return task, chunk, collect_chunk(CollectConfig(**cfg_dict), task, chunk)


# ------------------------------------------------------------------------------------------------- orchestration
def prepare(config: CollectConfig) -> list[tuple[str, int]]:
    """Write/verify dataset.json, remove partial shards, and list the chunks still to collect.

    Args:
        config: the collection.

    Returns:
        ``(task, chunk)`` of every chunk without a complete shard.

    Raises:
        ValueError: ``config.out`` holds a dataset collected with other settings.
    """
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    meta_path = out / META_NAME
    meta = config.meta()
    if meta_path.is_file():
        old = json.loads(meta_path.read_text())
        if old != meta:
            diff = sorted(k for k in set(old) | set(meta) if old.get(k) != meta.get(k))
            raise ValueError(f"{out} holds a dataset collected with other settings (differs in {diff}); "
                             "resume with the same arguments or choose a new --out")
    else:
        meta_path.write_text(json.dumps(meta, indent=1) + "\n")
    for p in out.glob("shards/*/*.tmp.npz"):
        p.unlink()  # partial shards of a killed run: redone below
    done = {(t, c) for t, c, _ in complete_shards(out)}
    return [(t, c) for t in config.tasks for c in range(config.num_chunks(t)) if (t, c) not in done]


def collect(config: CollectConfig, progress: bool = True) -> dict[str, Any]:
    """Collect every missing chunk (in ``workers`` processes, or as Ray tasks), then rebuild the index.

    Args:
        config: the collection (re-running it resumes).
        progress: show a progress bar.

    Returns:
        The stats (``stats.json``'s: per task, frames, kept, shards) with ``collected_frames`` and ``seconds``.

    Raises:
        ValueError: ``config.out`` holds a dataset collected with other settings.

    Example:
        >>> import tempfile
        >>> from rewarding_dino_gym.rendering.spec import RenderSpec
        >>> config = CollectConfig(out=Path(tempfile.mkdtemp()) / "data", random_episodes=1, expert_episodes=1,
        ...                        max_steps=5, render=RenderSpec(width=32, height=32))
        >>> stats = collect(config, progress=False)
        >>> stats["collected_frames"], stats["tasks"]["drawer-open-v3"]["episodes"]
        (10, {'random': 1, 'expert': 1})
    """
    todo = prepare(config)
    total = sum(config.num_chunks(t) for t in config.tasks)
    t0, frames = time.perf_counter(), 0
    bar = tqdm(total=total, initial=total - len(todo), unit="chunk", desc="collect", disable=not progress)
    cfg_dict = {**asdict(config), "render": config.render.to_dict(), "out": str(config.out)}
    cfg_dict.update(task_files=[], specs={t: s.to_dict() for t, s in config.specs.items()})
    jobs = [(cfg_dict, t, c) for t, c in todo]
    pool = None
    if config.ray:
        results = ray_imap_unordered(_worker, jobs, config.ray_address)
    elif config.workers == 1:
        results = map(_worker, jobs)
    else:
        # spawn: a forked child would inherit the parent's GL/EGL state
        pool = mp.get_context("spawn").Pool(config.workers)
        results = pool.imap_unordered(_worker, jobs)
    try:
        for task, _chunk, n in results:
            frames += n
            bar.update(1)
            bar.set_postfix(task=task, steps_per_s=f"{frames / (time.perf_counter() - t0):.0f}")
    finally:
        bar.close()
        if pool is not None:
            pool.terminate()
    stats = build_index(config.out)
    stats["collected_frames"] = frames
    stats["seconds"] = time.perf_counter() - t0
    return stats

"""``rdino episode``: an episode as an animation, what the head sees above the curves of what it pays.

Either a rollout (a policy acting in a task's env: the task's expert, random actions, a saved Stable-Baselines3
model or a ``module:callable``; every state rendered by
:class:`~rewarding_dino_gym.shaping.potentials.ModelPotential`'s renderer from the head's
nominal :class:`~.spec.RenderSpec`) or recorded views, read as ``rdino score`` reads them
(:func:`~.score.load_views`: frame folders, videos, one ``.npz``; resized by :func:`~.score.to_model_size`).
phi comes from one encoder pass per batch of ``batch_size`` states; the shaped reward of each step is
:func:`~.pbrs.pbrs`' ``base + scale * (gamma * phi' - phi)``, the rule every shaping wrapper applies. Recorded
views carry no success signal, so their base reward is 0 (the curve is the shaping term).

Output: the animation (GIF; MP4 only with an imageio ffmpeg plugin), one frame per state (frame k: state k, 0 the
first), its views above phi, the shaped reward and the env's own reward (rollouts), with a cursor at state k; and
a CSV of the curves beside it.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import imageio.v3 as iio
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from tqdm import tqdm

from rewarding_dino_gym.collect.policies import PolicySource
from rewarding_dino_gym.common.defaults import DEFAULT_BASE_REWARD, DEFAULT_GAMMA, DEFAULT_MAX_STEPS, DEFAULT_SCALE
from rewarding_dino_gym.evaluation.gallery import encoder_label, head_prompt, load_head
from rewarding_dino_gym.evaluation.score import load_views, to_model_size
from rewarding_dino_gym.model.precision import Precision
from rewarding_dino_gym.shaping.pbrs import ModelPotential, base_reward_value, check_gamma, pbrs, warn_outside_training
from rewarding_dino_gym.tasks.factory import expert_policy, make_task_env

if TYPE_CHECKING:
    import gymnasium as gym

    from rewarding_dino_gym.model.reward_model import RewardModel

DPI = 80  # the animation's pixels per inch: a 100-frame episode of two views stays under ~2 MB as a GIF


@dataclass
class EpisodeConfig:
    """What ``rdino episode`` animates.

    Attributes:
        head: the reward head: a model directory, shipped head name or hub repo (default: $RDINO_HEAD, else the
            shipped default head).
        task: the task rolled out (a catalogue task or one the head recorded); with --views it only picks the
            default prompt.
        policy: who acts in a rollout: expert (the task's), random, a saved SB3 model (path.zip is PPO;
            sb3:ALGO:path.zip) or module:callable returning a policy. Load only files you trust (SB3 unpickles).
        views: recorded views to animate instead of a rollout, as rdino score reads them: one folder of frames or
            one video per camera (the head's camera order), or one .npz.
        prompt: the goal text (default: the head's first training prompt of --task).
        out: the animation (.gif; .mp4 needs an imageio ffmpeg plugin); the CSV of its curves goes beside it.
        seed: the env's layout (reset(seed=...)) and the random policy's actions.
        max_steps: steps rolled out at most.
        after_success: stop a rollout this many steps after its first success (default: run to --max-steps or
            the episode's end).
        gamma: the learner's discount in the shaping, base + scale * (gamma * phi' - phi).
        scale: multiplies the shaping term gamma * phi' - phi.
        base_reward: a rollout's base reward: success (the env's binary success) or env (its own reward);
            recorded views have none (0).
        fps: animation frames (states) per second.
        batch_size: states per encoder pass.
        precision: the encoder's (``auto``: :func:`~.precision.resolve_encoder_numerics`: int8 for the
            surrogate on a CPU with the fast extra and no AMX, else bf16 where native, else fp32), ``bf16``,
            ``fp32`` or ``int8``.
        trust_remote_code: let the head's recorded task specs (a --task of your own it was trained on) import the code
            they name (the CLI registers them); without it only this package's tasks and registered ids resolve.

    Raises:
        ValueError: gamma outside [0, 1], out not a .gif or .mp4, or max_steps, fps or batch_size < 1.
    """

    head: str | None = None
    task: str | None = None
    policy: str = "expert"
    views: list[Path] = field(default_factory=list)
    prompt: str | None = None
    out: Path = Path("episode.gif")
    seed: int = 0
    max_steps: int = DEFAULT_MAX_STEPS
    after_success: int | None = None
    gamma: float = DEFAULT_GAMMA
    scale: float = DEFAULT_SCALE
    base_reward: Literal["success", "env"] = DEFAULT_BASE_REWARD
    fps: int = 10
    batch_size: int = 32
    precision: Precision = "auto"
    trust_remote_code: bool = False

    def __post_init__(self) -> None:
        self.out, self.views = Path(self.out), [Path(v) for v in self.views]
        self.gamma = check_gamma(self.gamma)
        if self.out.suffix.lower() not in (".gif", ".mp4"):
            raise ValueError(f"out={str(self.out)!r}: write a .gif (or an .mp4, with an imageio ffmpeg plugin)")
        if self.max_steps < 1 or self.fps < 1 or self.batch_size < 1:
            raise ValueError("max_steps, fps and batch_size must be >= 1")


@dataclass
class Episode:
    """One episode's K states and K-1 steps (step k leads from state k-1 to state k), and their curves.

    Attributes:
        frames: ``frames[k]``: the views of state k, one uint8 ``(H, W, 3)`` frame per camera.
        base: ``(K-1,)`` each step's base reward (0 for recorded views).
        terminated: ``(K-1,)`` whether each step terminated the episode.
        env_reward: ``(K-1,)`` the env's own reward of each step; None for recorded views.
        success: ``(K-1,)`` the env's success after each step; None for recorded views.
        phi: ``(K,)`` the head's potential of each state (:func:`score_episode` fills it).
        reward: ``(K-1,)`` each step's shaped reward, ``base + shaping``.
        shaping: ``(K-1,)`` each step's shaping term, ``scale * (gamma * phi' - phi)`` (phi' 0 after a
            termination).
    """

    frames: list[list[np.ndarray]]
    base: np.ndarray
    terminated: np.ndarray
    env_reward: np.ndarray | None = None
    success: np.ndarray | None = None
    phi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reward: np.ndarray = field(default_factory=lambda: np.zeros(0))
    shaping: np.ndarray = field(default_factory=lambda: np.zeros(0))


def make_policy(ref: str, task: str, env: gym.Env, seed: int) -> Callable[[Any], Any]:
    """The policy ``--policy`` names.

    Args:
        ref: ``expert`` (the task's), ``random``, an SB3 checkpoint (``path.zip``, ``sb3:ALGO:path.zip``) or
            ``module:callable`` (:class:`~.policies.PolicySource`, as ``rdino collect --policies`` loads them).
        task: the task (its expert; the saved policy's task).
        env: the env acted in (the random policy samples its action space).
        seed: seeds the random policy's action space.

    Returns:
        ``obs -> action``.
    """
    if ref == "expert":
        return expert_policy(task).get_action
    if ref == "random":
        env.action_space.seed(seed)
        return lambda obs: env.action_space.sample()
    return PolicySource.parse(f"{task}={ref}").load().get_action


def roll_out(config: EpisodeConfig, potential: ModelPotential, progress: bool = True) -> Episode:
    """The policy's episode from ``reset(seed=...)``: every state's views, each step's base reward, env reward,
    success and termination (``phi`` and the shaped reward not yet: :func:`score_episode`).

    The rollout ends at termination or truncation, at ``max_steps``, or ``after_success`` steps after the first
    success.

    Args:
        config: the episode's config (``task``, ``policy``, ``seed``, ``max_steps``, ``after_success``,
            ``base_reward``).
        potential: the head's potential (its renderer renders every state).
        progress: a progress bar over the steps.

    Returns:
        The episode.
    """
    env = make_task_env(config.task, seed=config.seed)
    try:
        potential.check_env(env)
        act = make_policy(config.policy, config.task, env, config.seed)
        obs, info = env.reset(seed=config.seed)
        frames, rows, first = [potential.frames(env)], [], None
        for t in tqdm(range(1, config.max_steps + 1), desc="roll out", unit="step", disable=not progress):
            obs, env_reward, terminated, truncated, info = env.step(act(obs))
            frames.append(potential.frames(env))
            base = base_reward_value(config.base_reward, obs, float(env_reward), info)
            rows.append((base, bool(terminated), float(env_reward), bool(info.get("success", False))))
            first = t if first is None and rows[-1][3] else first
            if terminated or truncated or (config.after_success is not None and first is not None
                                           and t - first >= config.after_success):
                break
    finally:
        env.close()
    base, term, env_r, succ = (np.array(c) for c in zip(*rows))
    return Episode(frames, base.astype(np.float64), term.astype(bool), env_r.astype(np.float64), succ.astype(bool))


def recorded(config: EpisodeConfig, model: RewardModel) -> Episode:
    """Recorded views as an episode with base reward 0 and no termination.

    Args:
        config: the episode's config (``views``: as :func:`~.score.load_views` reads them).
        model: the head (its cameras' order, and its image size: the views are resized to it).

    Returns:
        The episode (``phi`` not yet: :func:`score_episode`).

    Raises:
        ValueError: the views hold fewer than 2 frames.
    """
    cams = model.config.render.cameras
    views = [to_model_size(v, model.config.image_size) for v in load_views(config.views, cams)]
    n = len(views[0])
    if n < 2:
        raise ValueError(f"the recorded views hold {n} frame(s); an episode needs at least 2")
    return Episode([[v[k] for v in views] for k in range(n)], np.zeros(n - 1), np.zeros(n - 1, bool))


def score_episode(episode: Episode, potential: ModelPotential, config: EpisodeConfig) -> Episode:
    """Fill in phi of every state (one encoder pass per ``batch_size`` states) and the shaped reward of every
    step (:func:`~.pbrs.pbrs`).

    Args:
        episode: the episode (its ``frames``, ``base`` and ``terminated``); modified in place.
        potential: the head's potential.
        config: the episode's config (``batch_size``, ``gamma``, ``scale``).

    Returns:
        ``episode``, its ``phi``, ``reward`` and ``shaping`` set.
    """
    f, bs = episode.frames, config.batch_size
    episode.phi = np.concatenate([potential.from_frames(f[i : i + bs]) for i in range(0, len(f), bs)])
    episode.reward, episode.shaping, _ = pbrs(episode.phi[:-1], episode.phi[1:], episode.terminated, episode.base,
                                              config.gamma, config.scale)
    return episode


class EpisodeFigure:
    """The animation's figure: views on top, curves below (phi; shaped reward; env reward), a cursor per curve.

    ``lines`` holds the curves by name (``phi``, ``reward``, ``env_reward``): their data are the episode's. The
    static parts are drawn once; each frame redraws only the views, cursors and status line over them (blitting).

    Args:
        episode: the scored episode (:func:`score_episode`).
        cameras: the views' cameras, in the frames' order.
        title: the figure's title.

    Attributes:
        fig: the matplotlib figure.
        lines: curve name -> its line.
    """

    def __init__(self, episode: Episode, cameras: tuple[str, ...], title: str) -> None:
        curves = [("phi", "φ (potential)", np.arange(len(episode.phi)), episode.phi, "tab:orange"),
                  ("reward", "shaped reward", np.arange(1, len(episode.phi)), episode.reward, "tab:blue")]
        if episode.env_reward is not None:
            curves.append(("env_reward", "env reward", np.arange(1, len(episode.phi)), episode.env_reward,
                           "tab:gray"))
        v = len(cameras)
        self.fig = Figure(figsize=(max(2.2 * v, 4.4), 2.2 + 1.1 * len(curves)), dpi=DPI)
        FigureCanvasAgg(self.fig)
        grid = self.fig.add_gridspec(1 + len(curves), v, height_ratios=[2.4] + [1] * len(curves))
        self.images = []
        for i, (cam, frame) in enumerate(zip(cameras, episode.frames[0])):
            ax = self.fig.add_subplot(grid[0, i])
            self.images.append(ax.imshow(frame, interpolation="nearest", animated=True))
            ax.set_title(f"{cam} ({frame.shape[1]}x{frame.shape[0]})", fontsize=8)
            ax.set_axis_off()
        self.lines, self.cursors, self.dots = {}, [], []
        for r, (name, label, x, y, color) in enumerate(curves):
            ax = self.fig.add_subplot(grid[1 + r, :])
            self.lines[name] = ax.plot(x, y, color=color, lw=1.5)[0]
            self.dots.append((ax.plot([x[0]], [y[0]], "o", color=color, ms=4, animated=True)[0], x, y))
            self.cursors.append(ax.axvline(0, color="k", lw=0.8, animated=True))
            ax.set_ylabel(label, fontsize=7)
            ax.set_xlim(0, max(len(episode.phi) - 1, 1))
            ax.tick_params(labelsize=6)
        self.fig.axes[-1].set_xlabel("state (step)", fontsize=7)
        self.fig.suptitle(title, fontsize=8)
        self.fig.tight_layout(h_pad=0.3)
        self.status = self.fig.text(0.01, 0.005, "", fontsize=7, family="monospace", animated=True)
        self.fig.canvas.draw()
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def draw(self, episode: Episode, k: int) -> np.ndarray:
        """Draw the animation's frame of one state.

        Args:
            episode: the episode the figure was made for.
            k: the state (0: the first).

        Returns:
            The frame, uint8 ``(H, W, 3)``.
        """
        for image, frame in zip(self.images, episode.frames[k]):
            image.set_data(frame)
        for cursor, (dot, x, y) in zip(self.cursors, self.dots):
            cursor.set_xdata([k, k])
            j = int(np.clip(np.searchsorted(x, k), 0, len(x) - 1))
            dot.set_data([x[j]], [y[j]])
            dot.set_visible(bool(x[j] == k))  # no step reward at state 0
        reward = f"{episode.reward[k - 1]:+.3f}" if k else "   -  "
        self.status.set_text(f"state {k:3d}  φ {episode.phi[k]:.3f}  shaped {reward}")
        self.fig.canvas.restore_region(self.background)
        for artist in [*self.images, *self.cursors, *(d for d, _, _ in self.dots), self.status]:
            self.fig.draw_artist(artist)
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()


def write_animation(frames: list[np.ndarray], path: Path, fps: int) -> Path:
    """Write an animation: a GIF (imageio's pillow plugin, looping) or an MP4 (an imageio ffmpeg plugin).

    Args:
        frames: the frames, uint8 ``(H, W, 3)`` each, all one size.
        path: the file (``.gif``, else MP4); its folder is created.
        fps: frames per second.

    Returns:
        ``path``.

    Raises:
        ValueError: no imageio plugin writes the MP4 (``pip install imageio[ffmpeg]``, or write a .gif).

    Example:
        >>> import tempfile
        >>> frames = [np.full((8, 8, 3), v, np.uint8) for v in (0, 255)]
        >>> write_animation(frames, Path(tempfile.mkdtemp()) / "a.gif", fps=2).stat().st_size > 0
        True
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000 / fps, loop=0)
        return path
    try:
        iio.imwrite(path, np.stack(frames), fps=fps)
    except Exception as e:  # imageio raises plugin-specific errors when no backend writes MP4
        raise ValueError(f"cannot write {path} ({type(e).__name__}: {e}); MP4 needs `pip install imageio[ffmpeg]` "
                         "(or av): write a .gif instead") from e
    return path


def write_csv(episode: Episode, path: Path) -> Path:
    """Write the episode's curves as a CSV, one row per state (the step columns of state 0 are empty).

    Columns: ``state``, ``phi``, ``shaped_reward``, ``shaping``, ``base_reward``, ``env_reward``, ``success``
    (the last two empty for recorded views).

    Args:
        episode: the scored episode.
        path: the CSV file.

    Returns:
        ``path``.
    """
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["state", "phi", "shaped_reward", "shaping", "base_reward", "env_reward", "success"])
        for k, phi in enumerate(episode.phi):
            step = [] if k == 0 else [f"{episode.reward[k - 1]:.6f}", f"{episode.shaping[k - 1]:.6f}",
                                      f"{episode.base[k - 1]:.6f}"]
            if k and episode.env_reward is not None:
                step += [f"{episode.env_reward[k - 1]:.6f}", int(episode.success[k - 1])]
            w.writerow([k, f"{phi:.6f}", *(step + [""] * (5 - len(step)))])
    return path


def animate_episode(config: EpisodeConfig, model: RewardModel | None = None, progress: bool = True
                    ) -> tuple[Episode, EpisodeFigure]:
    """Roll out (or read) the episode, score it, write the animation and its CSV (``out`` with ``.csv``).

    Args:
        config: what to animate.
        model: the head, already loaded; None: loaded from ``config.head``.
        progress: progress bars.

    Returns:
        The episode and the figure, for inspection.

    Raises:
        ValueError: neither a task nor recorded views, recorded views without a prompt or task, fewer than 2
            recorded frames, or an MP4 no imageio plugin writes.

    Warns:
        OutsideTrainingWarning: the task rolled out is not one of the head's training tasks.

    Example:
        >>> import tempfile, warnings
        >>> out = Path(tempfile.mkdtemp()) / "episode.gif"
        >>> with warnings.catch_warnings():
        ...     warnings.simplefilter("ignore")  # the shipped heads run on the surrogate encoder
        ...     episode, _ = animate_episode(EpisodeConfig(head="rdino-surrogate-v2-s16d4-64m02-24task",
        ...                                                task="drawer-open-v3", max_steps=3, out=out),
        ...                                  progress=False)
        >>> len(episode.frames), episode.phi.shape, out.is_file(), out.with_suffix(".csv").is_file()
        (4, (4,), True, True)
    """
    if config.task is None and not config.views:
        raise ValueError("name a --task to roll out, or pass recorded --views")
    if config.task is None and not (config.prompt and config.prompt.strip()):
        raise ValueError("recorded --views need the goal: --prompt (or --task, for its default prompt)")
    model = model or load_head(config.head, config.precision)
    if config.task is not None and not config.views:
        warn_outside_training(model, task=config.task)
    prompt = config.prompt or head_prompt(model, config.task)
    potential = ModelPotential(model, prompt)
    episode = recorded(config, model) if config.views else roll_out(config, potential, progress)
    score_episode(episode, potential, config)
    what = (f"{config.task}, policy {config.policy}" if not config.views else "recorded views")
    title = (f"{what}: {prompt!r}; {encoder_label(model)}\nshaped = base + {config.scale:g}·"
             f"({config.gamma:g}·φ' − φ)" + (", base 0 (recorded)" if config.views else f", base {config.base_reward}"))
    figure = EpisodeFigure(episode, potential.spec.cameras, title)
    frames = [figure.draw(episode, k) for k in tqdm(range(len(episode.frames)), desc="animate", unit="frame",
                                                    disable=not progress)]
    write_animation(frames, config.out, config.fps)
    write_csv(episode, config.out.with_suffix(".csv"))
    return episode, figure


__all__ = ["Episode", "EpisodeConfig", "EpisodeFigure", "animate_episode"]

"""``rdino gallery``: pictures of what a reward head sees, with the potential it gives each picture.

Per task, the head's views exactly as its potential renders them (the model's :class:`~.spec.RenderSpec`,
``nominal()``: camera jitter off, through :class:`~.renderer.MultiViewRenderer`, the renderer
:class:`~rewarding_dino_gym.shaping.potentials.ModelPotential` itself uses) at reset and at later states of the
task's expert, spread evenly up to
its first success; each state with the phi the head gives it (one encoder pass per task). Output, under ``out``:
the frames as PNGs (``<task>/step<NNN>_<camera>.png``, the encoder's pixels byte for byte), one labelled sheet per
task (``<task>.png``) and a Markdown fragment (``gallery.md``, or spliced into ``page`` between
:data:`MARKERS`). A head trained on the surrogate encoder (``model.config.surrogate``) is labelled so everywhere.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from rewarding_dino_gym.common.defaults import DEFAULT_MAX_STEPS
from rewarding_dino_gym.common.plotting import subplots
from rewarding_dino_gym.hub.registry import default_head
from rewarding_dino_gym.model.precision import Precision
from rewarding_dino_gym.model.reward_model import RewardModel
from rewarding_dino_gym.rendering.renderer import release_renderers
from rewarding_dino_gym.shaping.pbrs import ModelPotential, warn_outside_training
from rewarding_dino_gym.tasks.catalogue import get_task
from rewarding_dino_gym.tasks.factory import expert_policy, make_task_env

#: The page lines between which ``page`` receives the fragment (the rest of the page is left as it is).
MARKERS = ("<!-- rdino-gallery -->", "<!-- /rdino-gallery -->")


@dataclass
class GalleryConfig:
    """What ``rdino gallery`` shows.

    Attributes:
        head: the reward head: a model directory, shipped head name or hub repo (default: $RDINO_HEAD, else the
            shipped default head).
        tasks: the tasks shown (default: the head's training tasks).
        out: the folder of the PNGs: one labelled sheet per task and a sub-folder of its exact frames.
        page: a Markdown page to write the fragment into, between <!-- rdino-gallery --> and
            <!-- /rdino-gallery --> lines, its image links relative to the page (a new page is created); default:
            OUT/gallery.md.
        seed: the env's layout (reset(seed=...)).
        states: states per task: reset, then states of the expert's episode spread evenly up to its first success.
        max_steps: the expert's step budget (its last step stands in for a success it never reaches).
        precision: the encoder's (``auto``: :func:`~.precision.resolve_encoder_numerics`: int8 for the
            surrogate on a CPU with the fast extra and no AMX, else bf16 where native, else fp32), ``bf16``,
            ``fp32`` or ``int8``.
        trust_remote_code: let the head's recorded task specs (a task of your own it was trained on) import the code
            they name (the CLI registers them); without it only this package's tasks and registered ids resolve.

    Raises:
        ValueError: states or max_steps < 1.
    """

    head: str | None = None
    tasks: tuple[str, ...] = ()
    out: Path = Path("gallery")
    page: Path | None = None
    seed: int = 0
    states: int = 3
    max_steps: int = DEFAULT_MAX_STEPS
    precision: Precision = "auto"
    trust_remote_code: bool = False

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.page = None if self.page is None else Path(self.page)
        self.tasks = tuple(self.tasks)
        if self.states < 1 or self.max_steps < 1:
            raise ValueError(f"states and max_steps must be >= 1, got {self.states} and {self.max_steps}")


@dataclass(frozen=True)
class GalleryState:
    """One state shown.

    Attributes:
        task: its task.
        prompt: the goal text it was scored under.
        step: the expert's step (0: reset).
        success: whether the task's success test held there.
        phi: the potential the head gives it.
        frames: camera -> the PNG of that view's frame.
    """

    task: str
    prompt: str
    step: int
    success: bool
    phi: float
    frames: dict[str, Path]


def load_head(head: str | os.PathLike | None, precision: Precision = "auto") -> RewardModel:
    """Load a head on the CPU, as ``rdino score`` loads one.

    Args:
        head: a model directory, shipped head name or hub repo; None: :func:`~.registry.default_head`.
        precision: the encoder's (``auto``: :func:`~.precision.resolve_encoder_numerics` for the CPU and weights).

    Returns:
        The model.
    """
    model = RewardModel.from_pretrained(head or default_head())
    model.image_encoder.precision = precision  # the one rule (precision.resolve_encoder_numerics), as rdino score
    return model


def head_prompt(model: RewardModel, task: str) -> str:
    """The goal text a task is shown under.

    Args:
        model: the head.
        task: the task.

    Returns:
        The head's first training prompt for ``task``, else the task's own first prompt.
    """
    return (model.config.training.prompts.get(task) or get_task(task).prompts)[0]


def encoder_label(model: RewardModel) -> str:
    """What the gallery calls a head's encoder.

    Args:
        model: the head.

    Returns:
        ``"surrogate encoder"`` for a head trained on the seeded random-init surrogate (its config's
        ``surrogate``), else ``"encoder <name>"``.
    """
    return "surrogate encoder" if model.config.surrogate else f"encoder {model.config.encoder_name}"


def expert_steps(task: str, seed: int, max_steps: int, states: int) -> list[int]:
    """The steps shown, from an episode of the expert's own (not rendered).

    Args:
        task: the task.
        seed: the env's layout (``reset(seed=...)``).
        max_steps: the expert's step budget (its last step stands in for a success it never reaches).
        states: how many steps.

    Returns:
        Up to ``states`` distinct steps spread evenly from reset (0) to the expert's first success (or the end of
        its episode), sorted.
    """
    env = make_task_env(task, seed=seed)
    try:
        obs, _ = env.reset(seed=seed)
        expert, last = expert_policy(task), max_steps
        for t in range(1, max_steps + 1):
            obs, _, terminated, truncated, info = env.step(expert.get_action(obs))
            if info.get("success") or terminated or truncated:
                last = t
                break
    finally:
        env.close()
    return sorted({int(round(s)) for s in np.linspace(0, last, states)})


def render_steps(task: str, seed: int, steps: list[int], potential: ModelPotential
                 ) -> list[tuple[int, bool, list[np.ndarray]]]:
    """The frames of the expert's episode at some steps, in a fresh env, rendered by the potential's own renderer.

    Args:
        task: the task.
        seed: the env's layout (``reset(seed=seed)``).
        steps: the steps to render (0: reset).
        potential: the head's potential (its renderer and render spec).

    Returns:
        ``(step, success, frames)`` per step: the frames one per camera, in the spec's order (the env is first
        checked to fit the potential: :meth:`~rewarding_dino_gym.shaping.potentials.ModelPotential.check_env`).
    """
    env = make_task_env(task, seed=seed)
    shots: list[tuple[int, bool, list[np.ndarray]]] = []
    try:
        potential.check_env(env)
        obs, info = env.reset(seed=seed)
        expert = expert_policy(task)
        for t in range(max(steps) + 1):
            if t:
                obs, _, _, _, info = env.step(expert.get_action(obs))
            if t in steps:
                shots.append((t, bool(info.get("success", False)), potential.frames(env)))
    finally:
        env.close()
    return shots


def task_states(model: RewardModel, task: str, config: GalleryConfig) -> list[GalleryState]:
    """Render, score (one encoder pass) and save one task's states: its frames' PNGs and its sheet.

    Args:
        model: the head.
        task: the task.
        config: the gallery's config (``out``, ``seed``, ``states``, ``max_steps``).

    Returns:
        The task's states.

    Warns:
        UserWarning: the task (or its prompt) is outside the head's training (its phi is untested).
    """
    warn_outside_training(model, task=task)
    prompt = head_prompt(model, task)
    potential = ModelPotential(model, prompt)
    shots = render_steps(task, config.seed, expert_steps(task, config.seed, config.max_steps, config.states),
                         potential)
    phis = potential.from_frames([frames for _, _, frames in shots])
    folder = config.out / task
    folder.mkdir(parents=True, exist_ok=True)
    states = []
    for (step, success, frames), phi in zip(shots, phis):
        paths = {}
        for cam, frame in zip(potential.spec.cameras, frames):
            paths[cam] = folder / f"step{step:03d}_{cam}.png"
            Image.fromarray(frame).save(paths[cam])
        states.append(GalleryState(task, prompt, step, success, float(phi), paths))
    draw_sheet(states, [frames for _, _, frames in shots], model, config.out / f"{task}.png")
    return states


def draw_sheet(states: list[GalleryState], frames: list[list[np.ndarray]], model: RewardModel, path: Path) -> Path:
    """Draw one task's sheet: states (rows) by views (columns), each frame at its own pixels (nearest), labelled
    with the step, success and phi.

    Args:
        states: the task's states.
        frames: each state's frames, one per camera.
        model: the head (its render spec, encoder label).
        path: the PNG to write.

    Returns:
        ``path``.
    """
    spec = model.config.render.nominal()
    rows, cols = len(states), len(spec.cameras)
    fig, axes = subplots(rows, cols, figsize=(2.3 * cols + 0.6, 2.3 * rows + 0.7), squeeze=False)
    for r, (state, views) in enumerate(zip(states, frames)):
        for c, (cam, frame) in enumerate(zip(spec.cameras, views)):
            ax = axes[r][c]
            ax.imshow(frame, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"{cam} ({frame.shape[1]}x{frame.shape[0]})", fontsize=9)
        label = "reset" if state.step == 0 else f"step {state.step}" + (" (success)" if state.success else "")
        axes[r][0].set_ylabel(f"{label}\nφ = {state.phi:.3f}", fontsize=9)
    fig.suptitle(f"{states[0].task}: {states[0].prompt!r}\n{encoder_label(model)}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    return path


def fragment(states: list[GalleryState], model: RewardModel, head: str, sheets: Path, base: Path) -> str:
    """The Markdown of the gallery: per task its sheet and a table of states (step, success, phi, frames).

    Args:
        states: every task's states.
        model: the head.
        head: the name the text gives the head.
        sheets: the folder of the sheets (``<task>.png``).
        base: the folder links are relative to (the page's).

    Returns:
        The Markdown.
    """
    spec = model.config.render.nominal()
    link = lambda p: Path(os.path.relpath(p, base)).as_posix()
    views = ", ".join(spec.cameras)
    lines = [f"Head `{head}` ({encoder_label(model)}); its views {views} at {spec.width}x{spec.height} px,",
             f"rendered from its RenderSpec with camera jitter off (fast={spec.fast}, mesh_keep={spec.mesh_keep}).",
             "φ: the head's potential, its score normalised by its training percentiles (~0 to ~1)."]
    for task in dict.fromkeys(s.task for s in states):
        rows = [s for s in states if s.task == task]
        trained = task in model.config.training.tasks
        lines += ["", f"### {task}", "", f"Prompt {rows[0].prompt!r}" + ("" if trained else
                  " (NOT a training task of this head: its φ here is untested)") + ".", "",
                  f"![{task}: {views}, {encoder_label(model)}]({link(sheets / f'{task}.png')})", "",
                  "| state | step | success | φ | frames |", "| --- | --- | --- | --- | --- |"]
        for s in rows:
            frames = " · ".join(f"[{cam}]({link(p)})" for cam, p in s.frames.items())
            state = "reset" if s.step == 0 else "expert"
            lines.append(f"| {state} | {s.step} | {'yes' if s.success else 'no'} | {s.phi:.4f} | {frames} |")
    return "\n".join(lines) + "\n"


def write_page(text: str, page: Path) -> Path:
    """Write text between the :data:`MARKERS` lines of a page, the rest of the page left as it is.

    Args:
        text: the fragment.
        page: the Markdown page; a new page (and its folder) holds only the markers and the text.

    Returns:
        ``page``.

    Raises:
        ValueError: an existing page does not hold one start marker line and, after it, one end marker line.

    Example:
        >>> import tempfile
        >>> page = Path(tempfile.mkdtemp()) / "gallery.md"
        >>> _ = page.write_text("# Gallery\\n<!-- rdino-gallery -->\\nold\\n<!-- /rdino-gallery -->\\nend\\n")
        >>> print(write_page("new\\n", page).read_text(), end="")
        # Gallery
        <!-- rdino-gallery -->
        new
        <!-- /rdino-gallery -->
        end
    """
    start, end = MARKERS
    if not page.is_file():
        page.parent.mkdir(parents=True, exist_ok=True)
        page.write_text(f"{start}\n{text}{end}\n")
        return page
    old = page.read_text()
    if old.count(start) != 1 or old.count(end) != 1 or old.index(start) > old.index(end):
        raise ValueError(f"{page} must hold one {start} line and, after it, one {end} line: the gallery goes between")
    head, rest = old.split(start, 1)
    page.write_text(f"{head}{start}\n{text}{end}{rest.split(end, 1)[1]}")
    return page


def make_gallery(config: GalleryConfig, model: RewardModel | None = None, progress: bool = True
                 ) -> list[GalleryState]:
    """Make the gallery: every task's states, frames and sheet, and the fragment (into ``config.page``, else
    ``out/gallery.md``).

    Args:
        config: what to show.
        model: the head, already loaded; None: loaded from ``config.head``.
        progress: a progress bar over the tasks.

    Returns:
        Every task's states.

    Raises:
        ValueError: no tasks are named and the head records no training tasks, or ``config.page`` lacks the
            markers.
    """
    model = model or load_head(config.head, config.precision)
    tasks = list(config.tasks) or list(model.config.training.tasks)
    if not tasks:
        raise ValueError("the head records no training tasks: name the tasks to show (--tasks)")
    states: list[GalleryState] = []
    for task in tqdm(tasks, desc="gallery", unit="task", disable=not progress):
        states += task_states(model, task, config)
        release_renderers()  # all at once, between tasks: no renderer outlives its env's task
    page = config.page or config.out / "gallery.md"
    name = Path(str(config.head or default_head())).name
    text = fragment(states, model, name, config.out, page.parent)
    if config.page is None:
        page.write_text(text)
    else:
        write_page(text, page)
    return states


__all__ = ["MARKERS", "GalleryConfig", "GalleryState", "make_gallery"]

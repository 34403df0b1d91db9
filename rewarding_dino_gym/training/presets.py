"""Pipeline presets: one scale of the whole pipeline (collect -> embed -> train -> evaluate) each.

``paper`` is the paper's recipe; ``cpu-quick`` is what ``rdino quickstart`` runs on a 2-core CPU (``cpu-small``:
the same at 224 px; ``cpu-quick-dinov2`` and ``paper-dinov2``: with DINOv2 ViT-S/14). Each preset names its image
encoder (``encoder``); its image size is a multiple of that encoder's patch size. What each preset costs on which
CPU: ``docs/results/benchmarks.md`` ("Presets").
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from rewarding_dino_gym.common.defaults import DEFAULT_MAX_STEPS
from rewarding_dino_gym.rendering.spec import DEFAULT_CAMERAS, PAPER_CAMERAS
from rewarding_dino_gym.tasks.catalogue import training_tasks

if TYPE_CHECKING:
    from rewarding_dino_gym.model.encoders import EncoderSpec


@dataclass(frozen=True)
class Preset:
    """Defaults for one scale of the whole pipeline (collect -> embed -> train -> evaluate).

    Attributes:
        image_size: render resolution (square).
        cameras: gripper camera first, then the second-view choices.
        tasks: training tasks (empty: the catalogue's 25 paper training tasks, pick-cube included).
        epochs: training epochs.
        pairs_per_epoch: pairs drawn per epoch.
        batch_size: pairs per optimiser step.
        lr: the AdamW learning rate (the peak, with a cosine schedule).
        lr_schedule: constant | cosine.
        random_episodes: random-policy training episodes per task.
        expert_episodes: expert training episodes per task.
        max_steps: steps per training episode.
        eval_episodes: random and expert episodes per task of the separately seeded evaluation set.
        note: one line on what the preset is for.
        encoder: the image encoder's timm model name (its family follows from it: DINOv3, DINOv2); None: the
            library's default encoder (``EncoderSpec``'s). ``rdino train`` refuses a named preset whose encoder is
            not its feature cache's.
        encoder_kwargs: timm build arguments of the encoder (``{"depth": 4}``: a reduced-depth surrogate for CPU RL;
            empty: the full ViT).
        rl_envs: vector envs the preset's PPO runs use (``python -m research.ppo --n-envs``).
        mesh_keep: fraction of each visual mesh's triangles rendered (``RenderSpec.mesh_keep``; 1: full meshes).

    Example:
        >>> p = preset("cpu-quick")
        >>> p.image_size, p.cameras, p.encoder_name
        (64, ('gripperPOV', 'corner'), 'vit_small_patch16_dinov3.lvd1689m')
    """

    image_size: int
    tasks: tuple[str, ...]
    epochs: int
    pairs_per_epoch: int
    batch_size: int
    random_episodes: int
    expert_episodes: int
    max_steps: int
    eval_episodes: int
    lr_schedule: str
    note: str
    cameras: tuple[str, ...] = PAPER_CAMERAS
    lr: float = 3e-4
    encoder: str | None = None
    encoder_kwargs: dict[str, Any] = field(default_factory=dict)
    rl_envs: int = 1
    mesh_keep: float = 1.0

    @property
    def encoder_name(self) -> str:
        """The encoder's timm model name, the default one resolved."""
        from rewarding_dino_gym.model.encoders import DEFAULT_ENCODER  # heavy (torch): only when asked

        return self.encoder or DEFAULT_ENCODER


# The paper's 24 Meta-World training tasks (tasks.json, split "train"), written out so that a preset's task list
# does not change when the catalogue grows (pick-cube is the paper's 25th, non-Meta-World task).
METAWORLD_PAPER_TASKS: tuple[str, ...] = (
    "assembly-v3", "disassemble-v3", "button-press-topdown-v3", "door-open-v3", "door-close-v3", "window-close-v3",
    "window-open-v3", "drawer-open-v3", "faucet-open-v3", "faucet-close-v3", "handle-press-v3", "handle-pull-v3",
    "handle-press-side-v3", "handle-pull-side-v3", "door-lock-v3", "door-unlock-v3", "stick-pull-v3", "stick-push-v3",
    "plate-slide-v3", "plate-slide-side-v3", "plate-slide-back-v3", "plate-slide-back-side-v3", "coffee-pull-v3",
    "coffee-push-v3",
)


def _paper_tasks() -> tuple[str, ...]:

    return tuple(training_tasks())


PRESETS: dict[str, Preset] = {
    # The paper's recipe: 25 tasks (24 Meta-World + pick-cube), 512 px, second view drawn from several scene
    # cameras, constant lr 3e-4.
    "paper": Preset(image_size=512, tasks=(), epochs=3000, pairs_per_epoch=100_000, batch_size=512,
                    random_episodes=16, expert_episodes=16, max_steps=DEFAULT_MAX_STEPS, eval_episodes=10,
                    lr_schedule="constant",
                    note="paper scale: 25 tasks at 512 px, 3000 epochs of 100k pairs; for a GPU machine"),
    # Embedding is the costly stage, so one scene camera (not two) and the time goes to more, more varied episodes
    # (16 + 16 per task: more object placements); with 2000x fewer pairs than the paper, lr 1e-3 with a cosine decay
    # converges where 3e-4 does not (docs/results/quality.md, "What the quickstart trades").
    "cpu-small": Preset(image_size=224, tasks=("drawer-open-v3", "door-open-v3", "button-press-topdown-v3"),
                        epochs=16, pairs_per_epoch=32768, batch_size=512, random_episodes=16, expert_episodes=16,
                        max_steps=150, eval_episodes=3, lr_schedule="cosine", cameras=DEFAULT_CAMERAS,
                        lr=1e-3, note="minutes on 2 CPU cores: 3 tasks at 224 px, 2 cameras, 16 epochs of 32k pairs"),
    # What `rdino quickstart` runs (issue 22): cpu-small's tasks, data and recipe at 64 px, where the full-depth
    # encoder embeds an order of magnitude faster and the head trains on 16 tokens per view. The trade is resolution
    # (docs/results/quality.md, "What the quickstart trades"); cpu-small stays for the 224 px look.
    "cpu-quick": Preset(image_size=64, tasks=("drawer-open-v3", "door-open-v3", "button-press-topdown-v3"),
                        epochs=16, pairs_per_epoch=32768, batch_size=512, random_episodes=16, expert_episodes=16,
                        max_steps=150, eval_episodes=3, lr_schedule="cosine", cameras=DEFAULT_CAMERAS,
                        lr=1e-3, note="rdino quickstart: cpu-small's 3 tasks and recipe at 64 px, 7-11 min on 2 CPU "
                                      "cores (AVX2-only: 10.2)"),
    # Learned-potential PPO on a 2-core CPU (issue 12): at 64 px a shaped step is dominated by MuJoCo rendering, so
    # the encoder is cut to 4 blocks and 8 SubprocVecEnv workers render in parallel. NOT the product's default
    # (224/512 px, the full ViT); benchmarks/bench_rl_config.py measures the trade-off against 224 px.
    "cpu-rl": Preset(image_size=64, tasks=("window-close-v3",), epochs=16, pairs_per_epoch=32768, batch_size=512,
                     random_episodes=16, expert_episodes=16, max_steps=150, eval_episodes=3, lr_schedule="cosine",
                     cameras=DEFAULT_CAMERAS, lr=1e-3, encoder_kwargs={"depth": 4}, rl_envs=8,
                     note="learned-potential PPO on 2 CPU cores: window-close at 64 px, 4-block surrogate, 8 envs"),
    # The default shipped head (issue 15): every paper Meta-World training task, so no registered training task's
    # default potential is untrained. 64 px and 2 cameras keep 24 tasks within a CPU run; the full-depth encoder
    # (not cpu-rl's 4 blocks), so the same preset is meaningful with pretrained weights.
    "cpu-24task": Preset(image_size=64, tasks=METAWORLD_PAPER_TASKS, epochs=24, pairs_per_epoch=65536,
                         batch_size=512, random_episodes=16, expert_episodes=16, max_steps=150, eval_episodes=3,
                         lr_schedule="cosine", cameras=DEFAULT_CAMERAS, lr=1e-3, rl_envs=8,
                         note="the shipped default head: all 24 paper Meta-World tasks at 64 px, 2 cameras, ~40 min"),
    # The head of the CPU RL grid (issue 20): cpu-rl's encoder (4 blocks) and cpu-24task's data over all 24 paper
    # Meta-World tasks, rendered with simplified meshes (mesh_keep 0.2, benchmarks/bench_render.py) to make PPO's
    # learned-potential runs cheaper per env step.
    "cpu-rl-24task": Preset(image_size=64, tasks=METAWORLD_PAPER_TASKS, epochs=24, pairs_per_epoch=65536,
                            batch_size=512, random_episodes=16, expert_episodes=16, max_steps=150, eval_episodes=3,
                            lr_schedule="cosine", cameras=DEFAULT_CAMERAS, lr=1e-3,
                            encoder_kwargs={"depth": 4}, rl_envs=8, mesh_keep=0.2,
                            note="the CPU RL grid's head: 24 tasks, 64 px, 4-block surrogate, simplified meshes"),
    # Issue 14's check that the pipeline runs unchanged on a non-Meta-World env: pick-cube beside one Meta-World
    # task, at the cpu-24task scale (64 px, the two cameras both suites name alike).
    "cpu-pick-cube": Preset(image_size=64, tasks=("pick-cube", "drawer-open-v3"), epochs=16, pairs_per_epoch=32768,
                            batch_size=512, random_episodes=16, expert_episodes=16, max_steps=150, eval_episodes=3,
                            lr_schedule="cosine", cameras=DEFAULT_CAMERAS, lr=1e-3, rl_envs=8,
                            note="pick-cube (Franka) + drawer-open at 64 px, 2 cameras: ~8 min on 2 CPU cores"),
    # cpu-quick with DINOv2 ViT-S/14: 56 px is the multiple of its 14 px patch with cpu-quick's 4x4 token grid
    # (64 px is no multiple of 14), so the head and its recipe see the same number of tokens per view.
    "cpu-quick-dinov2": Preset(image_size=56, tasks=("drawer-open-v3", "door-open-v3", "button-press-topdown-v3"),
                               epochs=16, pairs_per_epoch=32768, batch_size=512, random_episodes=16,
                               expert_episodes=16, max_steps=150, eval_episodes=3, lr_schedule="cosine",
                               cameras=DEFAULT_CAMERAS, lr=1e-3, encoder="vit_small_patch14_dinov2.lvd142m",
                               note="cpu-quick with DINOv2 ViT-S/14 at 56 px (its 4x4 token grid)"),
    # The paper's recipe with DINOv2 ViT-S/14: 448 px gives the paper's 32x32 token grid (512 px at patch 16), so the
    # head's shape and the feature cache's size are the paper's (518 px, the checkpoints' own 37x37 grid, would
    # skip the position-embedding interpolation at 1.34x the tokens).
    "paper-dinov2": Preset(image_size=448, tasks=(), epochs=3000, pairs_per_epoch=100_000, batch_size=512,
                           random_episodes=16, expert_episodes=16, max_steps=DEFAULT_MAX_STEPS, eval_episodes=10,
                           lr_schedule="constant", encoder="vit_small_patch14_dinov2.lvd142m",
                           note="paper scale with DINOv2 ViT-S/14: 25 tasks at 448 px (32x32 tokens); a GPU machine"),
}


def check_preset_encoder(name: str, spec: EncoderSpec, features: str | os.PathLike, default: str) -> None:
    """Refuse a named preset on a feature cache whose encoder is of another family than the preset's.

    Args:
        name: the preset's name.
        spec: the cache's :class:`~rewarding_dino_gym.model.encoders.EncoderSpec`.
        features: the cache (its path, for the message).
        default: the recipe of a run that names no preset: it fits any cache.

    Raises:
        ValueError: the preset's encoder family is not the cache's (the message names the presets that fit).
    """
    from rewarding_dino_gym.model.families import family_of  # heavy (torch): only when a run starts

    if name == default or family_of(preset(name).encoder_name).name == spec.family:
        return
    fits = sorted(n for n, p in PRESETS.items() if family_of(p.encoder_name).name == spec.family)
    raise ValueError(f"preset {name!r} is made for the encoder {preset(name).encoder_name}, but the feature cache "
                     f"{features} holds tokens of {spec.label()}: train with a preset for that encoder "
                     f"({', '.join(fits) or 'none yet'}), or leave --preset out (the {default!r} recipe)")


def preset(name: str) -> Preset:
    """A preset by name, its tasks resolved.

    Args:
        name: one of :data:`PRESETS` (``paper``, ``cpu-quick``, ...).

    Returns:
        A copy of the preset; empty ``tasks`` become the catalogue's paper training tasks.

    Raises:
        ValueError: an unknown name.

    Example:
        >>> len(preset("paper").tasks), preset("cpu-quick").tasks
        (25, ('drawer-open-v3', 'door-open-v3', 'button-press-topdown-v3'))
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose from {sorted(PRESETS)}")
    p = PRESETS[name]
    return Preset(**{**asdict(p), "tasks": p.tasks or _paper_tasks(), "encoder_kwargs": dict(p.encoder_kwargs)})

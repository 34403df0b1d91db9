"""Pipeline presets: one scale of the whole pipeline (collect -> embed -> train -> evaluate) each.

``paper`` is the paper's recipe; ``cpu-quick`` is what ``rdino quickstart`` runs on a 2-core CPU (``cpu-small``:
the same at 224 px).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from rewarding_dino_gym.common.defaults import DEFAULT_MAX_STEPS
from rewarding_dino_gym.rendering.spec import DEFAULT_CAMERAS, PAPER_CAMERAS
from rewarding_dino_gym.tasks.catalogue import training_tasks


@dataclass(frozen=True)
class Preset:
    """Defaults for one scale of the whole pipeline (collect -> embed -> train -> evaluate).

    Attributes:
        image_size: render resolution (square). ``cameras``: gripper camera first, then the second-view choices.
        tasks: training tasks (empty: the catalogue's 25 paper training tasks, pick-cube included).
        epochs / pairs_per_epoch / batch_size / lr / lr_schedule: the training recipe.
        random_episodes / expert_episodes / max_steps: training collection per task.
        eval_episodes: random and expert episodes per task of the separately seeded evaluation set.
        note: one line on what the preset is for.
        encoder_kwargs: timm build arguments of the encoder (``{"depth": 4}``: a reduced-depth surrogate for CPU RL;
            empty: the full ViT-S/16).
        rl_envs: vector envs the preset's PPO runs use (``python -m research.ppo --n-envs``).
        mesh_keep: fraction of each visual mesh's triangles rendered (``RenderSpec.mesh_keep``; 1: full meshes).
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
    encoder_kwargs: dict[str, Any] = field(default_factory=dict)
    rl_envs: int = 1
    mesh_keep: float = 1.0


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
    # ~23 minutes on 2 CPU cores with native bf16 (the embedding alone ~40 without). Embedding is the costly stage,
    # so one scene camera (not two) and the time goes to more, more varied episodes (16 + 16 per task: more object
    # placements); with 2000x fewer pairs than the paper, lr 1e-3 with a cosine decay converges where 3e-4 does not
    # (docs/results/quality.md, "What the quickstart trades").
    "cpu-small": Preset(image_size=224, tasks=("drawer-open-v3", "door-open-v3", "button-press-topdown-v3"),
                        epochs=16, pairs_per_epoch=32768, batch_size=512, random_episodes=16, expert_episodes=16,
                        max_steps=150, eval_episodes=3, lr_schedule="cosine", cameras=DEFAULT_CAMERAS,
                        lr=1e-3, note="minutes on 2 CPU cores: 3 tasks at 224 px, 2 cameras, 16 epochs of 32k pairs"),
    # What `rdino quickstart` runs (issue 22): cpu-small's tasks, data and recipe at 64 px. At 224 px the embedding
    # alone takes ~40 min on a 2-core CPU without native bf16 (fp32, ~8 img/s); at 64 px the full-depth ViT-S/16
    # embeds ~14x faster and the head trains on 16 tokens per view: the whole run took 6.6 min natively (bf16)
    # and 9.2 min emulating a CPU without native bf16 (fp32), same verdict. The trade is resolution
    # (docs/results/quality.md, "What the quickstart trades"); cpu-small stays for the 224 px look.
    "cpu-quick": Preset(image_size=64, tasks=("drawer-open-v3", "door-open-v3", "button-press-topdown-v3"),
                        epochs=16, pairs_per_epoch=32768, batch_size=512, random_episodes=16, expert_episodes=16,
                        max_steps=150, eval_episodes=3, lr_schedule="cosine", cameras=DEFAULT_CAMERAS,
                        lr=1e-3, note="rdino quickstart: cpu-small's 3 tasks and recipe at 64 px, 7-11 min on 2 CPU "
                                      "cores (AVX2-only: 10.2)"),
    # Learned-potential PPO on a 2-core CPU (issue 12): at 64 px a shaped step is dominated by MuJoCo rendering
    # (~5 ms per view on llvmpipe at any size up to 224 px), so the encoder is cut to 4 blocks (2.2 ms per env step
    # batched over 8 envs vs 5.7 for 12 blocks) and 8 SubprocVecEnv workers render in parallel. NOT the product's
    # default (224/512 px, full ViT-S/16); benchmarks/bench_rl_config.py measures the trade-off against 224 px.
    "cpu-rl": Preset(image_size=64, tasks=("window-close-v3",), epochs=16, pairs_per_epoch=32768, batch_size=512,
                     random_episodes=16, expert_episodes=16, max_steps=150, eval_episodes=3, lr_schedule="cosine",
                     cameras=DEFAULT_CAMERAS, lr=1e-3, encoder_kwargs={"depth": 4}, rl_envs=8,
                     note="learned-potential PPO on 2 CPU cores: window-close at 64 px, 4-block surrogate, 8 envs"),
    # The default shipped head (issue 15): every paper Meta-World training task, so no registered training task's
    # default potential is untrained. 64 px and 2 cameras keep 24 tasks at ~40 minutes on 2 cores; the full-depth
    # ViT-S/16 (not cpu-rl's 4 blocks), so the same preset is meaningful with pretrained DINOv3 weights.
    "cpu-24task": Preset(image_size=64, tasks=METAWORLD_PAPER_TASKS, epochs=24, pairs_per_epoch=65536,
                         batch_size=512, random_episodes=16, expert_episodes=16, max_steps=150, eval_episodes=3,
                         lr_schedule="cosine", cameras=DEFAULT_CAMERAS, lr=1e-3, rl_envs=8,
                         note="the shipped default head: all 24 paper Meta-World tasks at 64 px, 2 cameras, ~40 min"),
    # The head of the CPU RL grid (issue 20): cpu-rl's encoder (4 blocks) and cpu-24task's data over all 24 paper
    # Meta-World tasks, rendered with simplified meshes (mesh_keep 0.2: a 64 px view 0.44x the cost, mean pixel
    # difference 2.5/255; benchmarks/bench_render.py), so PPO's learned-potential runs cost ~8 ms per env step.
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
}


def preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose from {sorted(PRESETS)}")
    p = PRESETS[name]
    return Preset(**{**asdict(p), "tasks": p.tasks or _paper_tasks(), "encoder_kwargs": dict(p.encoder_kwargs)})

"""``rdino smoke``: render one task state (Meta-World or pick-cube) from two cameras and score it with a model."""

from __future__ import annotations

import argparse
import time
import warnings
from dataclasses import dataclass, field

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.common.defaults import DEFAULT_IMAGE_SIZE, DEFAULT_TASK
from rewarding_dino_gym.model.encoders import EncoderSpec, SurrogateEncoderWarning
from rewarding_dino_gym.model.families import get_family
from rewarding_dino_gym.model.reward_model import RewardModel, RewardModelConfig
from rewarding_dino_gym.registration import register_head_tasks
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.tasks.catalogue import default_prompt, is_builtin
from rewarding_dino_gym.tasks.factory import make_task_env


@dataclass
class SmokeConfig:
    """What ``rdino smoke`` renders and scores.

    Attributes:
        task: a catalogue task (Meta-World v3, pick-cube) or one the head at --head recorded.
        prompt: the goal text (default: the task's first catalogue prompt).
        head: a reward head: a model directory, shipped head name or hub repo (default: a fresh head on the
            seeded surrogate encoder).
        size: render and encoder resolution of the fresh head (ignored with --head: the head's own).
        seed: the env's layout and the fresh head's seed.
        trust_remote_code: let --head's recorded task specs (a --task of your own that the head was trained on)
            import the code they name; without it only this package's tasks and registered ids resolve.
    """

    task: str = DEFAULT_TASK
    prompt: str | None = None
    head: str | None = field(default=None, metadata={"deprecated_flags": ("--weights",)})
    size: int = DEFAULT_IMAGE_SIZE
    seed: int = 0
    trust_remote_code: bool = False


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino smoke``'s arguments: one per :class:`SmokeConfig` field.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, SmokeConfig)


def run(args: argparse.Namespace) -> int:
    """Run ``rdino smoke``: load the head (or build a fresh one on the surrogate), render the task's reset state
    from its cameras, score it and print the score.

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    c = config_from_args(SmokeConfig, args)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SurrogateEncoderWarning)
        if c.head:
            model = RewardModel.from_pretrained(c.head)
        else:
            model = RewardModel.from_config(RewardModelConfig(EncoderSpec(image_size=c.size, seed=c.seed), seed=c.seed,
                                                              render=RenderSpec(width=c.size, height=c.size)))
    if model.surrogate:
        title = get_family(model.config.encoder.family).title
        print(f"NOTE: surrogate encoder (seeded random-init {model.config.encoder.name}, not pretrained {title})")
    if c.head and not is_builtin(c.task):  # a task of the user's own that the head recorded
        register_head_tasks(c.head, trust_remote_code=c.trust_remote_code)
    prompt = c.prompt or default_prompt(c.task)
    env = make_task_env(c.task, seed=c.seed)
    try:
        env.reset(seed=c.seed)
        frames = MultiViewRenderer(model.config.render).render(env)
        score = model.score([f[None] for f in frames], prompt)[0]
    finally:
        env.close()
    cams = ", ".join(f"{c} {f.shape[1]}x{f.shape[0]}" for c, f in zip(model.config.render.cameras, frames))
    print(f"task={c.task} views=[{cams}] prompt={prompt!r} score={score:.4f} "
          f"encoder={model.image_encoder.fingerprint} ({time.perf_counter() - t0:.1f} s)")
    return 0

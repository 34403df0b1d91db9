"""Score a recorded episode offline with a reward model: one video or folder of frames per camera -> a reward curve.

``rewarding_dino_gym.evaluation.score.score_trajectory`` reads one view per camera, in the model's camera order
(folders of png/jpg frames, video files imageio reads: GIF always, MP4 with ``imageio[ffmpeg]``; or one ``.npz``
of ``(N, H, W, 3)`` arrays), centre-crops and resizes the frames to the model's size and scores every frame under
the prompt. It writes a CSV of per-frame scores and a PNG of the curve beside it. On arrays already in memory,
``RewardModel.score(views, prompt)`` gives the same scores; from the shell, ``rdino score MODEL VIEW ... --prompt``.

  python examples/score_video.py --views gripper.mp4 corner.mp4 --prompt "open the drawer"
  python examples/score_video.py --record drawer-open-v3 --steps 150   # no video yet: record an expert episode

A real robot's video scores the same way; a head trained on simulated frames is only as good there as its
training views were close to the camera's (README: sim-to-real).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: render without a display

import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from rewarding_dino_gym import MultiViewRenderer, RewardModel  # noqa: E402
from rewarding_dino_gym.evaluation.metrics import kendall_tau_b  # noqa: E402
from rewarding_dino_gym.evaluation.score import ScoreConfig, score_trajectory  # noqa: E402
from rewarding_dino_gym.hub.registry import default_head  # noqa: E402
from rewarding_dino_gym.tasks.catalogue import default_prompt  # noqa: E402
from rewarding_dino_gym.tasks.factory import expert_policy, make_task_env  # noqa: E402


def record(task: str, model: RewardModel, steps: int, folder: Path, seed: int = 0) -> list[Path]:
    """An expert episode of a catalogue task, rendered as the model's cameras: one folder of PNG frames each
    (lossless, so the scores are those of the rendered frames; a GIF's palette would shift them)."""
    env, expert = make_task_env(task, seed=seed), expert_policy(task)
    renderer = MultiViewRenderer(model.config.render.nominal())
    cams = model.config.render.cameras
    views = [folder / cam for cam in cams]
    for v in views:
        v.mkdir(parents=True, exist_ok=True)
    obs, _ = env.reset(seed=seed)
    for t in range(steps + 1):
        for v, frame in zip(views, renderer.render(env)):
            Image.fromarray(frame).save(v / f"{t:05d}.png")
        obs, *_ = env.step(expert.get_action(obs))
    env.close()
    return views


def main(argv: list[str] | None = None) -> np.ndarray:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", type=Path, default=None, help="a reward model directory (default: the shipped head)")
    p.add_argument("--views", type=Path, nargs="+", help="one video or frame folder per camera, or one .npz")
    p.add_argument("--prompt", help="the goal text (default with --record: the task's first prompt)")
    p.add_argument("--record", metavar="TASK", help="first record an expert episode of this task into --out's folder")
    p.add_argument("--steps", type=int, default=150, help="steps of the recorded episode")
    p.add_argument("--out", type=Path, default=Path("runs/score_video/scores.csv"), help="the CSV (PNG beside it)")
    a = p.parse_args(argv)
    if not (a.views or a.record) or (a.record is None and not a.prompt):
        p.error("pass --views VIEW ... --prompt TEXT, or --record TASK")
    model_dir = a.model or default_head()
    model = RewardModel.from_pretrained(model_dir)
    views = a.views or record(a.record, model, a.steps, a.out.parent / "frames")
    prompt = a.prompt or default_prompt(a.record)
    scores = score_trajectory(ScoreConfig(model=model_dir, prompt=prompt, views=views, out=a.out), model=model)
    # an expert's progress rises along its episode, so a good head's scores rise with the frame index
    tau = kendall_tau_b(scores, np.arange(len(scores), dtype=np.float64))
    print(f"{len(scores)} frames under {prompt!r}: first {scores[0]:.3f}, last {scores[-1]:.3f}, max "
          f"{scores.max():.3f}; Kendall tau with time {tau:.2f}. Wrote {a.out} and {a.out.with_suffix('.png')}")
    return scores


if __name__ == "__main__":
    main()

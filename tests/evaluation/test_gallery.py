"""rdino gallery: the frames are the renderer's for the head's spec, the printed phi is ModelPotential's on the same
state; and the committed docs gallery (docs/gallery.md) shows images that exist, made by a command that parses."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rewarding_dino_gym.cli.config import config_from_args
from rewarding_dino_gym.cli.main import build_parser
from rewarding_dino_gym.evaluation.gallery import MARKERS, GalleryConfig, make_gallery, write_page
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.shaping.pbrs import ModelPotential
from rewarding_dino_gym.tasks.catalogue import add_task
from rewarding_dino_gym.tasks.factory import expert_policy, make_task_env
from rewarding_dino_gym.tasks.spec import TaskSpec
from tests.tasks.test_task_spec import POINT
from tests.test_docs import classify, parse_blocks, shell_commands

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "gallery.md"


@pytest.fixture()
def point_task():
    spec = TaskSpec.from_dict(POINT)
    add_task(spec)  # the conftest's fixture forgets it after the test
    return spec.name


def direct_states(model, task, seed, steps):
    """(frames, phi) at each expert step from reset(seed): a fresh env, the spec's renderer, ModelPotential."""
    env = make_task_env(task, seed=seed)
    renderer = MultiViewRenderer(model.config.render.nominal())
    potential = ModelPotential(model, "reach the green ball")
    obs, info = env.reset(seed=seed)
    expert, out = expert_policy(task), {}
    for t in range(max(steps) + 1):
        if t:
            obs, _, _, _, info = env.step(expert.get_action(obs))
        if t in steps:
            out[t] = (renderer.render(env), potential(env, obs, info))
    env.close()
    return out


def test_gallery_shows_the_renderers_frames_and_the_potentials_phi(noisy_model, point_task, tmp_path):
    page = tmp_path / "docs" / "page.md"
    page.parent.mkdir()
    page.write_text(f"# Mine\n\nbefore\n\n{MARKERS[0]}\nold\n{MARKERS[1]}\n\nafter\n")
    cfg = GalleryConfig(tasks=(point_task,), out=tmp_path / "docs" / "assets", page=page, seed=3, states=3,
                        max_steps=40)
    states = make_gallery(cfg, model=noisy_model, progress=False)
    steps = [s.step for s in states]
    assert len(steps) == 3 and steps[0] == 0 and steps[1] < steps[2] <= 40
    assert [s.success for s in states] == [False, False, True]  # spread up to the expert's first success
    direct = direct_states(noisy_model, point_task, 3, steps)
    for s in states:
        frames, phi = direct[s.step]
        assert list(s.frames) == ["gripperPOV", "corner"]
        for cam, frame in zip(s.frames, frames):
            assert frame.shape == (32, 32, 3)
            assert np.array_equal(np.asarray(Image.open(s.frames[cam])), frame)  # the encoder's pixels, exactly
        assert s.phi == pytest.approx(phi, abs=1e-5)
    text = page.read_text()
    assert text.startswith("# Mine\n\nbefore\n\n") and text.endswith("\n\nafter\n") and "old" not in text
    assert "surrogate encoder" in text and "32x32" in text and "gripperPOV" in text
    rows = re.findall(r"^\| (?:reset|expert) \| (\d+) \| (yes|no) \| ([-\d.]+) \|", text, flags=re.M)
    assert [int(r[0]) for r in rows] == steps
    np.testing.assert_allclose([float(r[2]) for r in rows], [direct[t][1] for t in steps], atol=1e-4)
    links = re.findall(r"\]\(([^)]+\.png)\)", text)
    assert len(links) == 1 + 3 * 2 and all((page.parent / link).is_file() for link in links)
    assert (cfg.out / f"{point_task}.png").stat().st_size > 5000  # the labelled sheet


def test_a_page_without_markers_is_refused(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("# no markers\n")
    with pytest.raises(ValueError, match="rdino-gallery"):
        write_page("x\n", page)
    write_page("x\n", tmp_path / "new.md")
    assert (tmp_path / "new.md").read_text() == f"{MARKERS[0]}\nx\n{MARKERS[1]}\n"


def page_commands() -> list[list[str]]:
    blocks = [b for b in parse_blocks(PAGE) if b.lang == "bash"]
    return [c.args for b in blocks for c in map(classify, shell_commands(b.code)) if c.kind == "rdino"]


def test_the_docs_gallery_is_committed_and_its_commands_parse():
    commands = page_commands()
    assert [c[0] for c in commands if c[0] in ("gallery", "episode")][:2] == ["gallery", "episode"]
    parser = build_parser()
    for argv in commands:
        parser.parse_args(argv)  # the real parser (SystemExit on a bad flag)
    text = PAGE.read_text()
    assert "surrogate encoder" in text
    images = re.findall(r"\]\(([^)\s]+\.(?:png|gif))\)", text)
    assert images and [i for i in images if not (PAGE.parent / i).is_file()] == []
    gallery = config_from_args(GalleryConfig, parser.parse_args(next(c for c in commands if c[0] == "gallery")))
    assert gallery.page == Path("docs/gallery.md") and len(gallery.tasks) >= 4
    for task in gallery.tasks:  # every task of the command has its sheet on the page and its frames committed
        assert f"{gallery.out.relative_to('docs').as_posix()}/{task}.png" in images
        assert len(list((ROOT / gallery.out / task).glob("step*_*.png"))) == 2 * gallery.states
    gif = ROOT / next(Path(c[c.index("--out") + 1]) for c in commands if c[0] == "episode")
    assert gif.relative_to(ROOT / "docs").as_posix() in images and gif.stat().st_size <= 2_100_000
    rows = gif.with_suffix(".csv").read_text().splitlines()
    assert Image.open(gif).n_frames == len(rows) - 1  # one frame per state, as the CSV has rows

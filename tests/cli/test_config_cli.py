"""Stage CLIs generated from their config dataclasses: every field a flag, defaults from the fields, help from the
docstrings, Literal choices, bool pairs, nested configs rebuilt."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args, field_docs
from rewarding_dino_gym.cli.data import DataConfig
from rewarding_dino_gym.cli.heads import HeadsConfig
from rewarding_dino_gym.cli.main import SUBCOMMANDS, build_parser
from rewarding_dino_gym.cli.quickstart import QuickstartConfig
from rewarding_dino_gym.cli.smoke import SmokeConfig
from rewarding_dino_gym.collect.collector import CollectConfig
from rewarding_dino_gym.evaluation.episode_video import EpisodeConfig
from rewarding_dino_gym.evaluation.evaluate import EvalConfig
from rewarding_dino_gym.evaluation.gallery import GalleryConfig
from rewarding_dino_gym.evaluation.score import ScoreConfig
from rewarding_dino_gym.features.compress import CompressConfig
from rewarding_dino_gym.features.embed import EmbedConfig
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.training.loop import TrainConfig

GENERATED = {"embed": (EmbedConfig, ["data"]), "compress": (CompressConfig, ["feats"]),
             "evaluate": (EvalConfig, ["m", "d", "--out", "o"]), "score": (ScoreConfig, ["m", "v", "--prompt", "p"]),
             "collect": (CollectConfig, ["--out", "x"]), "train": (TrainConfig, ["feats", "--out", "run"]),
             "quickstart": (QuickstartConfig, []), "data": (DataConfig, ["root"]), "heads": (HeadsConfig, []),
             "smoke": (SmokeConfig, []), "gallery": (GalleryConfig, []), "episode": (EpisodeConfig, [])}
NO_FLAG = {"metadata", "specs"}  # free-form notes; the task specs collect resolves from --tasks and --task-files


def dests(parser: argparse.ArgumentParser, command: str) -> set[str]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    return {a.dest for a in sub._actions}


@pytest.mark.parametrize("command", sorted(GENERATED))
def test_every_field_has_a_flag_and_its_default(command):
    cls, required = GENERATED[command]
    parser = build_parser([command])
    have = dests(parser, command)
    for f in dataclasses.fields(cls):
        if f.name in ("render", *NO_FLAG):
            continue
        assert f.name in have, f"{cls.__name__}.{f.name} has no flag"
    args = parser.parse_args([command, *required])
    parsed = (config_from_args(cls, args) if command != "train" else
              __import__("rewarding_dino_gym.cli.train", fromlist=["x"]).config_from_args(args))
    defaults = cls(**{f.name: getattr(parsed, f.name) for f in dataclasses.fields(cls)
                      if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING})
    assert parsed == defaults  # the CLI's defaults are the dataclass's, written once


def test_collect_flattens_its_render_spec_with_the_outer_default():
    parser = build_parser(["collect"])
    assert {f.name for f in dataclasses.fields(RenderSpec)} <= dests(parser, "collect")
    from rewarding_dino_gym.cli.collect import config_from_args as collect_args

    c = collect_args(parser.parse_args(["collect", "--out", "x", "--size", "32", "--no-fast", "--jitter-rot", "2"]))
    assert c.render == dataclasses.replace(CollectConfig(out="x").render, width=32, height=32, fast=False,
                                           jitter_rot_deg=2.0)
    assert len(collect_args(parser.parse_args(["collect", "--out", "x", "--tasks", "paper"])).tasks) == 26


def test_types_choices_and_help():
    @dataclass
    class Cfg:
        """Toy.

        Attributes:
            path: where it goes.
            mode: the mode, ``a`` or ``b``.
            flag: turn it on.
            names / sizes: two lists.
            extra: JSON.
        """

        path: Path
        mode: Literal["a", "b"] = "a"
        flag: bool = False
        names: tuple[str, ...] = ("x",)
        sizes: list[int] | None = None
        extra: dict = field(default_factory=dict, metadata={"flags": ("-e",)})

    p = argparse.ArgumentParser()
    add_config_arguments(p, Cfg, positional=("path",))
    cfg = config_from_args(Cfg, p.parse_args(["out", "--mode", "b", "--flag", "--names", "u", "v", "--sizes", "3",
                                              "-e", '{"k": 1}']))
    assert cfg == Cfg(Path("out"), "b", True, ("u", "v"), [3], {"k": 1})
    assert config_from_args(Cfg, p.parse_args(["out"])) == Cfg(Path("out"))
    with pytest.raises(SystemExit):
        p.parse_args(["out", "--mode", "c"])
    assert field_docs(Cfg)["sizes"] == "two lists." and field_docs(Cfg)["mode"] == "the mode, a or b."
    assert "(default: a)" in p.format_help() and "--no-flag" in p.format_help()


def test_one_default_recipe_for_library_and_cli():
    """TrainConfig without a recipe and rdino train without flags both get cpu-small's; a preset fills only what
    is left None, and the fields it fills are those Preset and TrainConfig share."""
    from rewarding_dino_gym.cli.train import config_from_args
    from rewarding_dino_gym.training.checkpoint import resume_keys
    from rewarding_dino_gym.training.loop import DEFAULT_PRESET, PRESET_RECIPE, preset

    lib = TrainConfig(features="f", out="o")
    cli = config_from_args(build_parser(["train"]).parse_args(["train", "f", "--out", "o"]))
    assert lib == cli and lib.preset == DEFAULT_PRESET
    assert {k: getattr(lib, k) for k in PRESET_RECIPE} == {k: getattr(preset(DEFAULT_PRESET), k) for k in PRESET_RECIPE}
    assert set(PRESET_RECIPE) == {"epochs", "pairs_per_epoch", "batch_size", "lr", "lr_schedule"}
    paper = TrainConfig(features="f", out="o", preset="paper", lr=1e-4)
    assert (paper.epochs, paper.lr, paper.lr_schedule) == (3000, 1e-4, "constant")
    assert set(PRESET_RECIPE) <= set(resume_keys(lib)) and "device" not in resume_keys(lib)


def test_every_subcommand_is_generated_from_a_config_and_every_option_has_help():
    """No hand-written subcommand: each one's options are its config's fields, each with its docstring's help."""
    assert set(GENERATED) == set(SUBCOMMANDS)
    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    for command in SUBCOMMANDS:
        for action in subs[command]._actions:
            if action.dest != "help":
                assert (action.help or "").strip(), f"rdino {command} {action.option_strings or action.dest}: no help"


def test_a_shipped_heads_registry_name_works_in_the_cli(capsys):
    """rdino smoke --head NAME (the RL grid's head by its registry name) loads it, as evaluate/score do: every
    CLI that takes a head loads it through RewardModel.from_pretrained, which resolves registry names."""
    from rewarding_dino_gym.cli.main import main

    assert main(["smoke", "--head", "rdino-surrogate-v2-s16d4-64m02-24task", "--task", "window-close-v3"]) == 0
    out = capsys.readouterr().out
    assert "SURROGATE" in out.upper() and "gripperPOV 64x64" in out and "score=" in out

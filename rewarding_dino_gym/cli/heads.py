"""``rdino weights``: the shipped heads (list, verify, path, card), publishing (:mod:`~rewarding_dino_gym.publish`)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS, entry_dir, read_registry, shipped_weights
from rewarding_dino_gym.publish import model_card, publish, push, registry_entry, verify

Action = Literal["list", "verify", "path", "publish", "push", "card"]


@dataclass
class WeightsConfig:
    """What ``rdino weights`` does.

    Attributes:
        action: list the heads, verify their checksums, print a head's folder or model card, publish a trained
            head under a name (refused when its report loses to a baseline), or push a head to the Hub.
        name: the head's registry name (default: the registry's default head).
        repo_id: push: the Hub model repo, e.g. USER/rdino-head.
        token: push: a Hub token (default: your `hf auth login`).
        private: push: create the repo private.
        model: publish: the model directory (rdino train's best/).
        report: publish: its rdino evaluate report directory.
        no_default: publish: do not make it the registry's default.
        root: the heads folder (default: the package's weights/, the repository's weights/ in a checkout).
    """

    action: Action = field(default="list")
    name: str | None = None
    repo_id: str | None = None
    token: str | None = None
    private: bool = False
    model: Path | None = None
    report: Path | None = None
    no_default: bool = False
    root: Path | None = None


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, WeightsConfig, positional=("action", "name"))


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(WeightsConfig, args)
    root = cfg.root or PACKAGE_WEIGHTS
    if cfg.action == "path":
        print(shipped_weights(cfg.name) if cfg.root is None else entry_dir(root, registry_entry(root, cfg.name)))
        return 0
    if cfg.action == "publish":
        if not (cfg.name and cfg.model):
            raise ValueError("rdino weights publish NAME --model DIR --report DIR: NAME and --model are required")
        print(publish(cfg.model, cfg.report, root, cfg.name, make_default=not cfg.no_default))
        return 0
    reg = read_registry(root)
    name = cfg.name or reg["default"]
    if cfg.action == "card":
        print(model_card(root, name))
    elif cfg.action == "push":
        if not cfg.repo_id:
            raise ValueError("rdino weights push NAME --repo-id USER/REPO: --repo-id is required")
        print(push(root, name, cfg.repo_id, token=cfg.token, private=cfg.private))
    elif cfg.action == "verify":
        bad = verify(root)
        print("all checksums match" if not bad else "checksum MISMATCH: " + ", ".join(bad))
        return 0 if not bad else 1
    else:
        _print_heads(reg)
    return 0


def _print_heads(reg: dict) -> None:
    for name, e in reg["models"].items():
        enc = f"SURROGATE (recipe v{e.get('surrogate_recipe') or 1})" if e["surrogate"] else e["encoder_weights"]
        print(f"{'*' if name == reg['default'] else ' '} {name}: {e['image_size']} px, cameras {e['cameras']}, "
              f"encoder {enc} {e['encoder_fingerprint']}, tasks {', '.join(e['tasks'])}")

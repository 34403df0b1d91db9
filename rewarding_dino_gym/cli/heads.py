"""``rdino heads``: the shipped reward heads (list, verify, path, card), publishing
(:mod:`~rewarding_dino_gym.hub.publish`). ``rdino weights`` is 0.2's name of this subcommand (deprecated)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.hub.publish import model_card, publish, push, registry_entry, verify
from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS, entry_dir, read_registry, shipped_head

Action = Literal["list", "verify", "path", "publish", "push", "card", "ensemble"]


@dataclass
class HeadsConfig:
    """What ``rdino heads`` does.

    Attributes:
        action: list the heads, verify their checksums, print a head's folder or model card, publish a trained
            head under a name (refused when its report loses to a baseline), push a head to the Hub, or write an
            ensemble of heads (--members) into --model.
        name: the head's registry name (default: the registry's default head).
        repo_id: push: the Hub model repo, e.g. USER/rdino-head.
        token: push: a Hub token (default: your `hf auth login`).
        private: push: create the repo private.
        model: publish: the model directory (rdino train's best/); ensemble: the directory to write it into.
        report: publish: its rdino evaluate report directory.
        default: publish: make it the registry's default head (--no-default: keep the registry's default).
        root: the heads folder (default: the package's weights/, the repository's weights/ in a checkout).
        members: ensemble: the member heads (folders, shipped names or hub repos), trained on one encoder.
        pessimism: ensemble: k in mean - k * std over the members' normalised scores (0: their mean).
        half: ensemble: store its weights as float16 (half the file, as the shipped heads are).

    Example:
        >>> HeadsConfig("path", "rdino-surrogate-v2-s16d4-64m02-24task").root is None
        True
    """

    action: Action = field(default="list")
    name: str | None = None
    repo_id: str | None = None
    token: str | None = None
    private: bool = False
    model: Path | None = None
    report: Path | None = None
    default: bool = True
    root: Path | None = None
    members: tuple[str, ...] = ()
    pessimism: float = 0.0
    half: bool = False


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino heads``'s arguments: one per :class:`HeadsConfig` field, ``action`` and ``name`` positional.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, HeadsConfig, positional=("action", "name"))


def run(args: argparse.Namespace) -> int:
    """Run ``rdino heads ACTION [NAME]``: list, verify, path, card, publish, push or ensemble (printing the
    result).

    Args:
        args: the parsed flags.

    Returns:
        The exit status: 0, or 1 when ``verify`` finds a checksum mismatch.

    Raises:
        ValueError: ``publish`` without NAME and ``--model``, ``push`` without ``--repo-id``, ``ensemble`` without
            two ``--members`` and ``--model``, or an unknown head name.
    """
    cfg = config_from_args(HeadsConfig, args)
    root = cfg.root or PACKAGE_WEIGHTS
    if cfg.action == "path":
        print(shipped_head(cfg.name) if cfg.root is None else entry_dir(root, registry_entry(root, cfg.name)))
        return 0
    if cfg.action == "ensemble":
        print(write_ensemble(cfg.members, cfg.model, cfg.pessimism, cfg.half))
        return 0
    if cfg.action == "publish":
        if not (cfg.name and cfg.model):
            raise ValueError("rdino heads publish NAME --model DIR --report DIR: NAME and --model are required")
        print(publish(cfg.model, cfg.report, root, cfg.name, make_default=cfg.default))
        return 0
    reg = read_registry(root)
    name = cfg.name or reg["default"]
    if cfg.action == "card":
        print(model_card(root, name))
    elif cfg.action == "push":
        if not cfg.repo_id:
            raise ValueError("rdino heads push NAME --repo-id USER/REPO: --repo-id is required")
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


def write_ensemble(members: tuple[str, ...], out: Path | None, pessimism: float, half: bool = False) -> Path:
    """``rdino heads ensemble --members A B ... --model OUT``: the members' ensemble written into ``out``.

    Args:
        members: the member heads (folders, shipped names or hub repos), trained on one encoder; they share the
            first one's image encoder.
        out: the model directory to write the ensemble into.
        pessimism: k in ``mean - k * std`` over the members' normalised scores (0: their mean).
        half: store its weights as float16.

    Returns:
        ``out``.

    Raises:
        ValueError: fewer than two members or no ``out`` (and members that do not share their encoder, views
            and text encoder).
    """
    from rewarding_dino_gym.model.ensemble import make_ensemble  # heavy: torch; only for this action
    from rewarding_dino_gym.model.reward_model import RewardModel  # heavy: torch; only for this action

    if out is None or len(members) < 2:
        raise ValueError("rdino heads ensemble --members HEAD HEAD [...] --model OUT: two or more --members and "
                         "--model are required")
    first = RewardModel.from_pretrained(members[0])
    models = [first, *(RewardModel.from_pretrained(m, image_encoder=first.image_encoder) for m in members[1:])]
    import torch  # heavy; only for this action

    dtype = torch.float16 if half else torch.float32
    return make_ensemble(models, list(members), pessimism).save_pretrained(out, dtype=dtype)

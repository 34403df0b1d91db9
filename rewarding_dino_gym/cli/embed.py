"""``rdino embed``: :func:`rewarding_dino_gym.features.embed.embed`, its flags from :class:`EmbedConfig`."""

from __future__ import annotations

import argparse

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.features.embed import EmbedConfig, choose_encoder_weights, embed
from rewarding_dino_gym.model.families import LEGACY_FAMILY, get_family


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino embed``'s arguments: one per :class:`EmbedConfig` field, ``dataset`` positional.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, EmbedConfig, positional=("dataset",))


def run(args: argparse.Namespace) -> int:
    """Run ``rdino embed``: pick the encoder's weights by the one rule
    (:func:`~rewarding_dino_gym.model.encoders.choose_encoder_weights`), embed (or resume), and print the cache's
    encoder (SURROGATE when it is the random init).

    Args:
        args: the parsed flags (``--ray-address`` implies ``--ray``).

    Returns:
        0, the exit status.
    """
    cfg = config_from_args(EmbedConfig, args, encoder_weights=choose_encoder_weights(args.encoder_weights,
                                                                                      args.encoder_name),
                           ray=args.ray or bool(args.ray_address))
    cache = embed(cfg)
    enc = cache.meta["encoder"]
    title = get_family(enc.get("family") or LEGACY_FAMILY).title  # caches before families: DINOv3's
    label = f" (SURROGATE: random-init, not pretrained {title})" if enc["surrogate"] else ""
    print(f"feature cache {cache.root}: {len(cache.rows)} rows x {cache.cameras}, encoder {enc['name']} "
          f"fingerprint {enc['fingerprint']}{label}")
    return 0

"""``rdino embed``: :func:`rewarding_dino_gym.features.embed.embed`, its flags from :class:`EmbedConfig`."""

from __future__ import annotations

import argparse

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.features.embed import EmbedConfig, choose_encoder_weights, embed


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, EmbedConfig, positional=("dataset",))


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(EmbedConfig, args, encoder_weights=choose_encoder_weights(args.encoder_weights,
                                                                                      args.encoder_name),
                           ray=args.ray or bool(args.ray_address))
    cache = embed(cfg)
    enc = cache.meta["encoder"]
    label = " (SURROGATE: random-init, not pretrained DINOv3)" if enc["surrogate"] else ""
    print(f"feature cache {cache.root}: {len(cache.rows)} rows x {cache.cameras}, encoder {enc['name']} "
          f"fingerprint {enc['fingerprint']}{label}")
    return 0

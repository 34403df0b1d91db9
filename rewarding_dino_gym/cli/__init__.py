"""``rdino``: one subcommand per stage, each generated from the stage's config dataclass (:mod:`.config`)."""

from rewarding_dino_gym._deprecated import forward_names

# the 0.1 module cli.py's names (main, build_parser), for one release
__getattr__ = forward_names(__name__)

"""Stage 1, collect: random, expert and saved-policy rollouts rendered into an on-disk dataset (``rdino collect``)."""

from rewarding_dino_gym._deprecated import forward_names

# the 0.1 module collect.py's names, for one release
__getattr__ = forward_names(__name__)

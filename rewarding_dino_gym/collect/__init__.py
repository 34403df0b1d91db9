"""Stage 1, collect: random, expert and saved-policy rollouts rendered into an on-disk dataset (``rdino collect``)."""

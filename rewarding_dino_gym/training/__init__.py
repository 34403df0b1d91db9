"""Stage 3, train: RankNet on state pairs from a feature cache (``rdino train``), its batches, checkpoints, DDP and
presets."""

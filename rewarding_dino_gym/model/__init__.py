"""The reward model: frozen image and text encoders (DINOv3 formats, the seeded surrogate), the FiLM reward head,
precision, provenance, and :class:`~.reward_model.RewardModel` (config.json + safetensors)."""

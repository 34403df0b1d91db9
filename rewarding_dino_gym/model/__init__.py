"""The reward model: frozen image and text encoders (DINOv3 formats, the seeded surrogate), the FiLM reward head,
precision, provenance, and :class:`~.reward_model.RewardModel` (config.json + safetensors)."""

from rewarding_dino_gym._deprecated import forward_names

# the 0.1 module model.py's names, for one release
__getattr__ = forward_names(__name__)

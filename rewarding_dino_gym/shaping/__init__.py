"""Stage 5, shape: potential-based reward shaping with a learned potential, one module per framework: gymnasium
(:mod:`.pbrs`, :mod:`.gym_vector`), Stable-Baselines3 (:mod:`.sb3`), TorchRL (:mod:`.torchrl_transform`), plus the
potential's diagnostics."""

from rewarding_dino_gym._deprecated import forward_names

# the 0.1 module shaping.py's names, for one release
__getattr__ = forward_names(__name__)

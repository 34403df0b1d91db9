"""Stage 5, shape: potential-based reward shaping with a learned potential, one module per framework: gymnasium
(:mod:`.pbrs`, :mod:`.gym_vector`), Stable-Baselines3 (:mod:`.sb3`), TorchRL (:mod:`.torchrl_transform`); the
potentials (:mod:`.potentials`), the render-into-info wrapper of the batched paths (:mod:`.views`), and the
potential's diagnostics (:mod:`.diagnostics`)."""

"""Pixels the encoder sees: :class:`~.renderer.RenderSpec` (recorded in datasets and model configs), the multi-view
MuJoCo renderer, simplified render meshes, headless-GL setup."""

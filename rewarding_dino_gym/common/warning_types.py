"""The package's warning categories, in one light module so that any layer can raise them and users can filter
them without importing torch (``warnings.filterwarnings("ignore", category=rewarding_dino_gym.SurrogateHeadWarning)``).
"""

from __future__ import annotations

#: Where to read how to get real DINOv3 weights and train a real head (the docs site's runbook page).
RUNBOOK = "https://rewarding-dino.github.io/rewarding_dino_gym/guides/real-dinov3/"


class SurrogateEncoderWarning(UserWarning):
    """Issued whenever the random-init surrogate stands in for pretrained encoder weights (DINOv3, DINOv2)."""


class SurrogateHeadWarning(SurrogateEncoderWarning):
    """A reward head trained on the seeded random-init surrogate encoder (not pretrained weights) shapes rewards.

    Issued once per head per process by the registered ids, :func:`rewarding_dino_gym.make_shaped` and
    :func:`rewarding_dino_gym.make_shaped_vec`; a subclass of :class:`SurrogateEncoderWarning`, so ignoring that
    category silences both.

    Example:
        >>> import warnings
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("ignore", SurrogateEncoderWarning)
        ...     warnings.warn("a head trained on the surrogate", SurrogateHeadWarning)
        >>> caught
        []
    """


class OutsideTrainingWarning(UserWarning):
    """A learned potential is used on a task or prompt its head was not trained on."""

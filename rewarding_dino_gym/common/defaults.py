"""The one set of shaping defaults, used by every wrapper, registered id, vector helper and example; and the
RankNet constants the training, pair sampling, metrics and reports share.

A stdlib-only leaf, so the registry (imported by ``import rewarding_dino_gym``) can read it without loading
MuJoCo or torch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

#: SB3 PPO's default discount: shaping is potential-based only with the learner's own gamma.
DEFAULT_GAMMA = 0.99
#: Multiplies ``gamma * phi(s') - phi(s)``. Measured with SB3 default PPO on window-close-v3
#: (docs/results/rl-grid.md, "A CPU result"): with phi in ~[0, 1] and a success reward of 1, scale 1 solved 0/3
#: seeds in 250k steps (analytic phi) while scale 10 solved 3/3 (analytic) and 3/3 with the learned phi.
DEFAULT_SCALE = 10.0
#: The sparse base reward the shaping is added to: the env's binary ``info["success"]`` (the paper's setting).
DEFAULT_BASE_REWARD = "success"

#: ``"success"``, ``"env"`` or ``f(obs, env_reward, info) -> float``.
BaseReward = str | Callable[[Any, float, dict], float]

#: RankNet's temperature: P(a > b) = sigmoid((s_a - s_b) / tau); the paper trains with 2.
DEFAULT_TAU = 2.0
#: Pairs are ordered by the analytic reward only when their normalised rewards differ by at least this.
DEFAULT_MIN_DELTA = 0.01

#: The encoder's input side in pixels and every render's default: DINOv3 ViT-S/16's pretraining resolution, the
#: paper's (224 / 16 = 14 x 14 patches).
DEFAULT_IMAGE_SIZE = 224
#: The task a command or config uses when none is named (the paper's running example).
DEFAULT_TASK = "drawer-open-v3"
#: Episode length cap: Meta-World v3's own truncation, used for every suite's collection and ids alike.
DEFAULT_MAX_STEPS = 500

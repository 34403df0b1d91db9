"""Several reward heads over one image encoder, their normalised scores combined: one encoder pass, K head passes.

Why: a learned potential's failures in RL are its *false tops*, states it scores near its maximum far from the
goal, where a PPO policy stops (the RL grids' φ probes). Heads trained on other data or seeds rank most states
alike but have false tops of their own, each where the other does not (the same states scored by two heads,
``research/results/rl-grid-s345/phi_probe_oldhead``). Combining them dilutes each member's false top: every member's
raw score is first mapped to ~[0, 1] by its own 5th/95th score percentiles (what the shaping wrapper does to a
single head), then ``mean - pessimism * std`` over the members is the ensemble's score, so states where members
disagree score lower (with two members, ``pessimism=1`` is their minimum).

An ensemble is a :class:`~rewarding_dino_gym.model.reward_model.RewardModel` like any other: ``config.json``
(members, pessimism; its training record's ``score_percentiles`` is ``[0, 1]``, since its score is normalised
already) and one ``head.safetensors`` holding every member's weights (``members.<i>.<name>``). It is refused
unless all its members were trained on the same encoder, views and text encoder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import torch
from torch import nn

from rewarding_dino_gym.model.head import HeadConfig, RewardHead


@dataclass
class EnsembleMember:
    """One member head of an ensemble.

    Attributes:
        name: where the member came from (a shipped head's name or a folder); recorded, never loaded again.
        score_percentiles: its 5th/95th validation score percentiles, which map its raw score to ~[0, 1].
        head: its head's shape.
    """

    name: str
    score_percentiles: tuple[float, float]
    head: HeadConfig

    def __post_init__(self) -> None:
        if isinstance(self.head, dict):
            self.head = HeadConfig(**self.head)
        lo, hi = (float(x) for x in self.score_percentiles)
        if not hi > lo:
            raise ValueError(f"member {self.name!r}: score_percentiles {list(self.score_percentiles)} must rise "
                             "(a head trained by rdino train records them)")
        self.score_percentiles = (lo, hi)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "score_percentiles": list(self.score_percentiles), "head": self.head.to_dict()}


@dataclass
class EnsembleConfig:
    """What an ensemble combines, and how.

    Attributes:
        members: the member heads (at least two).
        pessimism: ``k`` in ``mean - k * std`` over the members' normalised scores (0: their mean).
    """

    members: tuple[EnsembleMember, ...] = field(default_factory=tuple)
    pessimism: float = 0.0

    def __post_init__(self) -> None:
        self.members = tuple(m if isinstance(m, EnsembleMember) else EnsembleMember(**m) for m in self.members)
        if len(self.members) < 2:
            raise ValueError(f"an ensemble needs at least 2 member heads, got {len(self.members)}")
        if not self.pessimism >= 0:
            raise ValueError(f"pessimism must be >= 0 (0: the members' mean), got {self.pessimism}")

    def to_dict(self) -> dict[str, Any]:
        return {"members": [m.to_dict() for m in self.members], "pessimism": float(self.pessimism)}


class EnsembleHead(nn.Module):
    """The ensemble's head: every member scores, each score is normalised by its member's percentiles, and
    ``mean - pessimism * std`` (population std over members) is returned.

    Shapes as :class:`~rewarding_dino_gym.model.head.RewardHead`: ``tokens`` ``(N, V, T, D)``, ``goal``
    ``(N, G)`` or ``(G,)`` (or a table with ``goal_index``); output ``(N,)``.

    Args:
        config: the members and the pessimism.

    Example:
        >>> cfg = HeadConfig(num_tokens=4, token_dim=8, goal_dim=6, hidden=(16, 8), film_layers=1)
        >>> ens = EnsembleHead(EnsembleConfig((EnsembleMember("a", (0.0, 2.0), cfg),
        ...                                    EnsembleMember("b", (-1.0, 1.0), cfg)), pessimism=1.0))
        >>> ens(torch.zeros(3, 2, 4, 8), torch.zeros(6)).shape
        torch.Size([3])
    """

    def __init__(self, config: EnsembleConfig) -> None:
        super().__init__()
        self.config = config
        self.members = nn.ModuleList(RewardHead(m.head) for m in config.members)
        p = torch.tensor([m.score_percentiles for m in config.members], dtype=torch.float32)
        self.register_buffer("offset", p[:, 0].clone(), persistent=False)
        self.register_buffer("span", (p[:, 1] - p[:, 0]).clone(), persistent=False)

    def member_scores(self, tokens: torch.Tensor, goal: torch.Tensor,
                      goal_index: torch.Tensor | None = None) -> torch.Tensor:
        """Every member's normalised score, ``(K, N)``."""
        raw = torch.stack([m(tokens, goal, goal_index).float() for m in self.members])
        return (raw - self.offset[:, None]) / self.span[:, None]

    def forward(self, tokens: torch.Tensor, goal: torch.Tensor, goal_index: torch.Tensor | None = None
                ) -> torch.Tensor:
        z = self.member_scores(tokens, goal, goal_index)
        return z.mean(0) - self.config.pessimism * z.std(0, unbiased=False)


def build_head(head: HeadConfig, ensemble: EnsembleConfig | None) -> nn.Module:
    """A config's head: an :class:`EnsembleHead` when it has ``ensemble``, else a single
    :class:`~rewarding_dino_gym.model.head.RewardHead`."""
    return EnsembleHead(ensemble) if ensemble is not None else RewardHead(head)


def _check_members(models: Sequence[Any], names: Sequence[str]) -> None:
    """Refuse members that do not share the encoder, the views and the text encoder (one encoder pass for all)."""
    if len(models) != len(names) or len(models) < 2:
        raise ValueError(f"give at least 2 member heads, one name each (got {len(models)} heads, {len(names)} names)")
    first = models[0].config
    for model, name in zip(models[1:], names[1:]):
        c = model.config
        for what, a, b in (("encoder fingerprint", first.encoder_fingerprint, c.encoder_fingerprint),
                           ("encoder", first.encoder.label(), c.encoder.label()),
                           ("render spec", first.render.nominal(), c.render.nominal()),
                           ("text encoder", first.text_encoder_fingerprint, c.text_encoder_fingerprint)):
            if a != b:
                raise ValueError(f"ensemble member {name!r} has {what} {b!r}, but {names[0]!r} has {a!r}: the members "
                                 "of an ensemble share one encoder pass, so they must be trained on the same "
                                 "encoder, views and text encoder")
        if c.ensemble is not None:
            raise ValueError(f"ensemble member {name!r} is an ensemble itself: pass its members instead")
        if not c.training.score_percentiles:
            raise ValueError(f"ensemble member {name!r} records no score_percentiles: train it with rdino train")


def make_ensemble(models: Sequence[Any], names: Sequence[str], pessimism: float = 0.0) -> Any:
    """A :class:`~rewarding_dino_gym.model.reward_model.RewardModel` whose head is the ensemble of ``models``.

    Args:
        models: the member heads' models (loaded, e.g. with ``RewardModel.from_pretrained``), on one encoder.
        names: where each came from (recorded in the ensemble's config).
        pessimism: ``k`` in ``mean - k * std`` over the members' normalised scores.

    Returns:
        The ensemble's model, sharing the first member's encoders; save it with ``save_pretrained``.

    Raises:
        ValueError: fewer than two members, or members of different encoders, views or text encoders.
    """
    from rewarding_dino_gym.model.reward_model import RewardModel  # that module builds heads through this one

    _check_members(models, names)
    ens = EnsembleConfig(tuple(EnsembleMember(n, tuple(m.config.training.score_percentiles), m.config.head)
                               for m, n in zip(models, names)), pessimism)
    head = EnsembleHead(ens)
    for member, model in zip(head.members, models):
        member.load_state_dict(model.head.state_dict())
    first = models[0].config
    tasks = [t for t in first.training.tasks if all(t in m.config.training.tasks for m in models)]
    training = replace(first.training, tasks=tasks, score_percentiles=[0.0, 1.0],
                       prompts={t: p for t, p in first.training.prompts.items() if t in tasks},
                       held_out_prompts={t: p for t, p in first.training.held_out_prompts.items() if t in tasks},
                       val_accuracy=None)
    config = replace(first, ensemble=ens, training=training,
                     metadata={"ensemble_of": list(names), "surrogate_encoder": bool(first.surrogate)})
    return RewardModel(config, models[0].image_encoder, head, models[0]._text_encoder)

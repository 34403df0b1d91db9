"""The RankNet pairwise logistic loss (paper, "Pairwise Ranking Loss")."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from rewarding_dino_gym.common.defaults import DEFAULT_MIN_DELTA, DEFAULT_TAU  # noqa: F401  (DEFAULT_TAU: also losses')


def pairwise_logistic_loss(delta_s: torch.Tensor, y: torch.Tensor, tau: float = DEFAULT_TAU) -> torch.Tensor:
    """Mean of ``log(1 + exp(-y * delta_s / tau))`` over pairs.

    ``softplus`` evaluates the expression without overflow, so ``|delta_s| = 1e4`` gives a finite loss and
    gradient (``log1p(exp(.))`` would give ``inf`` there).

    Args:
        delta_s: ``(P,)`` score differences ``s0 - s1``.
        y: ``(P,)`` labels, +1 where the first element is preferred, -1 where the second is.
        tau: temperature; lower values punish mis-ordered pairs harder.

    Returns:
        The scalar loss (0, still attached to the graph, for no pairs).

    Raises:
        ValueError: ``tau <= 0``, or the shapes differ.

    Example:
        >>> import torch
        >>> round(float(pairwise_logistic_loss(torch.tensor([0.0]), torch.tensor([1.0]))), 4)  # log 2
        0.6931
    """
    if tau <= 0:
        raise ValueError(f"tau must be > 0, got {tau}")
    if delta_s.shape != y.shape:
        raise ValueError(f"delta_s {tuple(delta_s.shape)} and y {tuple(y.shape)} must have the same shape")
    if delta_s.numel() == 0:
        # Keeps the graph connected so a batch without valid pairs is a no-op step, not a crash.
        return delta_s.sum() * 0.0
    return F.softplus(-y.to(delta_s.dtype) * delta_s / tau).mean()


def ranknet_loss(
    s0: torch.Tensor,
    s1: torch.Tensor,
    r0: torch.Tensor,
    r1: torch.Tensor,
    tau: float = DEFAULT_TAU,
    min_delta: float = DEFAULT_MIN_DELTA,
) -> torch.Tensor:
    """RankNet loss from predicted scores and (normalised) ground-truth rewards.

    Pairs with ``|r0 - r1| < min_delta`` express no strict preference and are excluded (paper: 0.01 on
    rewards normalised per task).

    Args:
        s0: ``(P,)`` predicted scores of the pairs' first states.
        s1: ``(P,)`` predicted scores of their second states.
        r0: ``(P,)`` ground-truth (normalised) rewards of the first states.
        r1: ``(P,)`` ground-truth rewards of the second states.
        tau: RankNet's temperature (paper: 2).
        min_delta: the smallest reward difference that counts as a preference.

    Returns:
        The mean pairwise logistic loss over the pairs kept (0 when none is).

    Raises:
        ValueError: the four tensors differ in shape, or ``tau <= 0``.

    Example:
        >>> import torch
        >>> s0, s1 = torch.tensor([2.0, 0.0]), torch.tensor([0.0, 0.0])
        >>> r0, r1 = torch.tensor([1.0, 0.5]), torch.tensor([0.0, 0.5])
        >>> round(float(ranknet_loss(s0, s1, r0, r1, tau=2.0)), 4)  # only the first pair counts
        0.3133
    """
    if not (s0.shape == s1.shape == r0.shape == r1.shape):
        raise ValueError(
            f"s0, s1, r0, r1 must share one shape, got {tuple(s0.shape)}, {tuple(s1.shape)}, "
            f"{tuple(r0.shape)}, {tuple(r1.shape)}"
        )
    dr = (r0 - r1).to(s0.dtype)
    valid = dr.abs() >= min_delta
    return pairwise_logistic_loss((s0 - s1)[valid], torch.sign(dr[valid]), tau)

"""RankNet loss: hand computation, exclusion of near-equal pairs, numerical stability."""

from __future__ import annotations

import math

import pytest
import torch

from rewarding_dino_gym.training.losses import pairwise_logistic_loss, ranknet_loss


def test_matches_hand_computation():
    s0 = torch.tensor([1.0, -0.5, 3.0])
    s1 = torch.tensor([0.0, 0.5, 1.0])
    r0 = torch.tensor([0.9, 0.2, 0.1])
    r1 = torch.tensor([0.1, 0.6, 0.7])
    tau = 2.0
    # y = +1, -1, -1
    expected = (math.log1p(math.exp(-1 * 1.0 / tau)) + math.log1p(math.exp(1 * -1.0 / tau))
                + math.log1p(math.exp(1 * 2.0 / tau))) / 3
    assert ranknet_loss(s0, s1, r0, r1, tau=tau).item() == pytest.approx(expected, rel=1e-6)


def test_excludes_pairs_below_threshold():
    s0, s1 = torch.tensor([5.0, 1.0]), torch.tensor([0.0, 0.0])
    r0, r1 = torch.tensor([0.505, 1.0]), torch.tensor([0.5, 0.0])
    only_second = math.log1p(math.exp(-1.0 / 2.0))
    assert ranknet_loss(s0, s1, r0, r1).item() == pytest.approx(only_second, rel=1e-6)
    none = ranknet_loss(s0[:1], s1[:1], r0[:1], r1[:1])
    assert none.item() == 0.0


def test_stable_at_large_score_differences():
    ds = torch.tensor([1e4, -1e4], requires_grad=True)
    y = torch.tensor([-1.0, 1.0])  # both badly mis-ordered
    loss = pairwise_logistic_loss(ds, y, tau=2.0)
    assert torch.isfinite(loss) and loss.item() == pytest.approx(5e3, rel=1e-6)
    loss.backward()
    assert torch.isfinite(ds.grad).all()
    good = pairwise_logistic_loss(torch.tensor([1e4]), torch.tensor([1.0]))
    assert good.item() == pytest.approx(0.0, abs=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError, match="tau"):
        pairwise_logistic_loss(torch.zeros(2), torch.ones(2), tau=0)
    with pytest.raises(ValueError, match="share one shape"):
        ranknet_loss(torch.zeros(2), torch.zeros(3), torch.zeros(2), torch.zeros(2))

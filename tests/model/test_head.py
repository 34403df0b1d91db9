"""Reward head: shapes, FiLM identity at init, FiLM conditioning learnt from the goal."""

from __future__ import annotations

import pytest
import torch

from rewarding_dino_gym.model.head import HeadConfig, RewardHead
from rewarding_dino_gym.training.losses import ranknet_loss


def small_head(**kw):
    return RewardHead(HeadConfig(num_views=2, num_tokens=4, token_dim=8, goal_dim=6, **kw))


def test_paper_layer_sizes():
    head = RewardHead(HeadConfig())
    assert [lin.out_features for lin in head.linears] == [4096, 512, 64, 8]
    assert head.linears[0].in_features == 2 * 196 * 4
    assert all(p.kernel_size == (1,) and p.out_channels == 4 and p.in_channels == 384 for p in head.proj)
    assert head.film.widths == (4096, 512, 64)
    # FiLM layers carry no LayerNorm affine of their own; the last (unmodulated) one does.
    assert [n.elementwise_affine for n in head.norms] == [False, False, False, True]


def test_shape_checks():
    head = small_head()
    assert head(torch.randn(5, 2, 4, 8), torch.randn(5, 6)).shape == (5,)
    with pytest.raises(ValueError, match=r"tokens must be \(N, 2, 4, 8\)"):
        head(torch.randn(5, 1, 4, 8), torch.randn(6))
    with pytest.raises(ValueError, match="goal embedding"):
        head(torch.randn(5, 2, 4, 8), torch.randn(4, 6))


def test_film_starts_as_identity():
    head = small_head()
    tokens = torch.randn(3, 2, 4, 8)
    torch.testing.assert_close(head(tokens, torch.randn(6)), head(tokens, torch.randn(6)))


def test_film_learns_goal_dependent_ranking():
    """Two goals ask for opposite orders of the same states; only FiLM can tell them apart."""
    torch.manual_seed(0)
    head = small_head()
    tokens = torch.randn(64, 2, 4, 8)
    progress = tokens[:, 0, 0, 0]  # the "reward" is one token feature
    goal_a, goal_b = torch.zeros(6), torch.zeros(6)
    goal_a[0], goal_b[1] = 1.0, 1.0
    opt = torch.optim.Adam(head.parameters(), lr=1e-3)
    i, j = torch.randint(0, 64, (2, 4096))
    for _ in range(150):
        for goal, r in ((goal_a, progress), (goal_b, -progress)):
            s = head(tokens, goal)
            loss = ranknet_loss(s[i], s[j], r[i], r[j])
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        sa, sb = head(tokens, goal_a), head(tokens, goal_b)
    corr_a = torch.corrcoef(torch.stack([sa, progress]))[0, 1]
    corr_b = torch.corrcoef(torch.stack([sb, progress]))[0, 1]
    assert corr_a > 0.8 and corr_b < -0.8


def _conv1d_reference(head: RewardHead, tokens: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    from rewarding_dino_gym.model.head import conv1d_reference_forward

    return conv1d_reference_forward(head, tokens, goal.unsqueeze(0).expand(len(tokens), -1))


def test_batched_projection_equals_conv1d_formulation():
    torch.manual_seed(3)
    head = RewardHead(HeadConfig(num_views=2, num_tokens=16, token_dim=32, goal_dim=6, hidden=(64, 32, 16, 8)))
    with torch.no_grad():  # FiLM off identity, so the goal path is compared too
        for p in head.film.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    tokens, goal = torch.randn(7, 2, 16, 32), torch.randn(6)
    with torch.no_grad():
        torch.testing.assert_close(head(tokens, goal), _conv1d_reference(head, tokens, goal), rtol=1e-5, atol=1e-5)
        # 16-bit tokens are promoted outside autocast, used as they are inside it
        torch.testing.assert_close(head(tokens.half(), goal), _conv1d_reference(head, tokens.half().float(), goal),
                                   rtol=1e-5, atol=1e-5)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            fast = head(tokens.bfloat16(), goal).float()
    ref = _conv1d_reference(head, tokens, goal).detach()
    assert float((fast - ref).abs().max()) < 0.05 * float(ref.abs().max()) + 0.05

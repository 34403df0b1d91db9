"""The reward head of Rewarding DINO: token projections, a FiLM-conditioned MLP and a scalar score.

Architecture (paper, "Model Architecture"):

* per view, four 1x1 convolutions project every ``D``-dim patch token to 4 values (equivalent to one
  ``Linear(D, 4)`` applied to each token);
* the projections of all views are flattened and concatenated;
* Linear layers of sizes 4096, 512, 64 and 8, each followed by LayerNorm and LeakyReLU;
* the first three are modulated by FiLM, ``gamma * x + beta``, whose parameters a small generator MLP computes
  from the goal (text) embedding;
* a final Linear gives the scalar score.

Where FiLM sits: ``Linear -> LayerNorm -> FiLM -> LeakyReLU``. LayerNorm re-centres and re-scales every sample's
features, so a FiLM placed *before* it would be largely undone (a goal-dependent shift of all features, or a
uniform scale, vanishes under normalisation). Placed after it, FiLM takes the role of LayerNorm's own affine
parameters, now conditioned on the goal, and the nonlinearity that follows lets consecutive modulated layers
compose (as in the FiLM paper, which modulates after batch norm and before the ReLU). The modulated LayerNorms
therefore have no affine parameters of their own.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
from torch import nn


@dataclass
class HeadConfig:
    """Shape of a :class:`RewardHead`.

    Attributes:
        num_views: camera views concatenated per sample.
        num_tokens: patch tokens per view (``(H/16) * (W/16)``).
        token_dim: encoder embedding size (384 for ViT-S).
        goal_dim: text embedding size (384 for all-MiniLM-L6-v2).
        proj_per_token: 1x1 convolutions per token (paper: 4).
        hidden: widths of the MLP layers (paper: 4096, 512, 64, 8).
        film_layers: how many of the first MLP layers FiLM modulates (paper: 3).
        film_hidden: width of the FiLM generator's hidden layer.
        negative_slope: LeakyReLU slope.

    Raises:
        ValueError: ``film_layers`` exceeds the hidden layers, or a size is below 1.

    Example:
        >>> HeadConfig(num_tokens=196).hidden
        (4096, 512, 64, 8)
        >>> HeadConfig(**HeadConfig(num_tokens=16).to_dict()) == HeadConfig(num_tokens=16)
        True
    """

    num_views: int = 2
    num_tokens: int = 196
    token_dim: int = 384
    goal_dim: int = 384
    proj_per_token: int = 4
    hidden: tuple[int, ...] = field(default=(4096, 512, 64, 8))
    film_layers: int = 3
    film_hidden: int = 128
    negative_slope: float = 0.01

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        if self.film_layers > len(self.hidden):
            raise ValueError(f"film_layers={self.film_layers} exceeds the {len(self.hidden)} hidden layers")
        for name in ("num_views", "num_tokens", "token_dim", "goal_dim", "proj_per_token"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"HeadConfig.{name} must be >= 1, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        """The config as a JSON-able dict (``config.json``'s ``head``).

        Returns:
            Field name -> value (``hidden`` as a list).
        """
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d


class FiLMGenerator(nn.Module):
    """MLP mapping a goal embedding to (gamma, beta) for each modulated layer.

    The output layer starts at zero, so at initialisation gamma = 1 and beta = 0: the head begins as an
    unconditioned MLP and learns how the goal should modulate it.

    Args:
        goal_dim: the goal embedding's size.
        hidden: the generator's hidden width.
        widths: the width of each modulated layer.
    """

    def __init__(self, goal_dim: int, hidden: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.widths = tuple(widths)
        self.net = nn.Sequential(nn.Linear(goal_dim, hidden), nn.LeakyReLU(), nn.Linear(hidden, 2 * sum(widths)))
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, goal: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """The FiLM parameters of each goal.

        Args:
            goal: ``(U, G)`` goal embeddings.

        Returns:
            One ``(gamma, beta)`` per modulated layer, each ``(U, width)``.
        """
        out = self.net(goal)
        params, start = [], 0
        for w in self.widths:
            gamma = 1.0 + out[:, start : start + w]
            beta = out[:, start + w : start + 2 * w]
            params.append((gamma, beta))
            start += 2 * w
        return params


class RewardHead(nn.Module):
    """FiLM-conditioned reward head over the patch tokens of several views.

    Shapes: ``tokens`` is ``(N, V, T, D)`` (views, tokens per view, token dim) and ``goal`` is ``(N, G)`` or
    ``(G,)`` (broadcast to all N); the output is ``(N,)``. With ``goal_index`` (``(N,)`` integers), ``goal`` is a
    table ``(U, G)`` of distinct goals and row ``i`` is scored under ``goal[goal_index[i]]``: the FiLM generator
    then runs once per distinct goal instead of once per row (in training, a batch of 1,024 states has a handful of
    prompts, and the generator is a third of the head's multiply-adds).

    Args:
        config: the head's shape.

    Example:
        >>> import torch
        >>> from rewarding_dino_gym.model.head import HeadConfig, RewardHead
        >>> head = RewardHead(HeadConfig(num_views=2, num_tokens=4, token_dim=8, goal_dim=6))
        >>> head(torch.randn(3, 2, 4, 8), torch.randn(6)).shape
        torch.Size([3])
        >>> head(torch.randn(3, 2, 4, 8), torch.randn(2, 6), goal_index=torch.tensor([0, 1, 0])).shape
        torch.Size([3])
    """

    def __init__(self, config: HeadConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        # One Conv1d(kernel 1) per view = the paper's four 1x1 convolutions applied to every token.
        self.proj = nn.ModuleList(nn.Conv1d(c.token_dim, c.proj_per_token, kernel_size=1) for _ in range(c.num_views))
        widths = (c.num_views * c.num_tokens * c.proj_per_token, *c.hidden)
        self.linears = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.norms = nn.ModuleList(
            nn.LayerNorm(w, elementwise_affine=i >= c.film_layers) for i, w in enumerate(c.hidden)
        )
        self.act = nn.LeakyReLU(c.negative_slope)
        self.film = FiLMGenerator(c.goal_dim, c.film_hidden, c.hidden[: c.film_layers])
        self.out = nn.Linear(c.hidden[-1], 1)

    def forward(self, tokens: torch.Tensor, goal: torch.Tensor, goal_index: torch.Tensor | None = None) -> torch.Tensor:
        """Score N states under their goals.

        Args:
            tokens: ``(N, V, T, D)`` patch tokens.
            goal: ``(N, G)``, ``(G,)`` (every row's), or with ``goal_index`` a table ``(U, G)``.
            goal_index: ``(N,)`` row -> goal table index; None: ``goal`` is per row or shared.

        Returns:
            Scores ``(N,)``.

        Raises:
            ValueError: a shape differs from the config's.
        """
        c = self.config
        if tokens.ndim != 4 or tuple(tokens.shape[1:]) != (c.num_views, c.num_tokens, c.token_dim):
            raise ValueError(
                f"tokens must be (N, {c.num_views}, {c.num_tokens}, {c.token_dim}), got {tuple(tokens.shape)}"
            )
        film = self.film(self._goal_table(goal, goal_index, tokens))
        if goal_index is not None:
            # index_select, not film[index]: advanced indexing's backward accumulates in a nondeterministic order on
            # the CPU, and an exact resume needs bitwise-equal gradients
            index = goal_index.to(tokens.device)
            film = [(gamma.index_select(0, index), beta.index_select(0, index)) for gamma, beta in film]
        x = self.project(tokens)
        for i, (lin, norm) in enumerate(zip(self.linears, self.norms)):
            x = norm(lin(x))
            if i < len(film):
                gamma, beta = film[i]
                x = gamma * x + beta
            x = self.act(x)
        return self.out(x).squeeze(-1)

    def _goal_table(self, goal: torch.Tensor, goal_index: torch.Tensor | None, tokens: torch.Tensor) -> torch.Tensor:
        """The goals the FiLM generator runs on: ``(N, G)``, or ``(1, G)`` (one goal, broadcast), or ``(U, G)``."""
        c, n = self.config, tokens.shape[0]
        goal = goal.to(dtype=self.out.weight.dtype, device=tokens.device)
        if goal_index is not None:
            if goal.ndim != 2 or goal.shape[1] != c.goal_dim or goal_index.shape != (n,):
                raise ValueError(f"with goal_index, goal must be (U, {c.goal_dim}) and goal_index ({n},); got "
                                 f"{tuple(goal.shape)} and {tuple(goal_index.shape)}")
            return goal
        if goal.ndim == 1 and goal.shape == (c.goal_dim,):
            return goal.unsqueeze(0)  # FiLM's (1, width) parameters broadcast over the N rows
        if goal.shape != (n, c.goal_dim):
            raise ValueError(f"goal embedding must be ({n}, {c.goal_dim}) or ({c.goal_dim},), got {tuple(goal.shape)}")
        return goal

    def project(self, tokens: torch.Tensor) -> torch.Tensor:
        """The per-view 1x1 convolutions of every token, flattened per view and concatenated.

        One batched matmul over all views instead of a ``Conv1d`` per view over transposed (non-contiguous)
        tokens: the same function and parameters (``proj.<v>.weight`` ``(K, D, 1)``, ``proj.<v>.bias``), so saved
        heads load unchanged, at a fraction of the cost. Under autocast the 16-bit tokens are used as they are;
        outside it they are promoted to the head's dtype.

        Args:
            tokens: ``(N, V, T, D)`` patch tokens.

        Returns:
            ``(N, V*K*T)``, each view's ``(K, T)`` flattened in ``Conv1d``'s order.
        """
        w = torch.stack([p.weight[..., 0] for p in self.proj])  # (V, K, D)
        b = torch.stack([p.bias for p in self.proj])  # (V, K)
        if not torch.is_autocast_enabled(tokens.device.type):
            tokens = tokens.to(w.dtype)
        y = torch.matmul(tokens, w.transpose(1, 2).unsqueeze(0))  # (N, V, T, K): contiguous (N*V) batched matmul
        return (y.transpose(2, 3) + b[None, :, :, None].to(y.dtype)).flatten(1)  # Conv1d's (K, T) order per view


def conv1d_reference_forward(head: RewardHead, tokens: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """The head as first written: one ``Conv1d`` per view over transposed tokens, goal ``(N, G)``.

    The reference :meth:`RewardHead.project` must equal (tests), and the "previous loop" of
    ``benchmarks/bench_train.py``. Not for use: it is several times slower.

    Args:
        head: the head whose parameters are used.
        tokens: ``(N, V, T, D)`` patch tokens.
        goal: ``(N, G)`` goal embeddings.

    Returns:
        Scores ``(N,)``, equal to ``head(tokens, goal)`` up to float rounding.
    """
    x = torch.cat([p(tokens[:, v].transpose(1, 2)).flatten(1) for v, p in enumerate(head.proj)], dim=1)
    film = head.film(goal)
    for i, (lin, norm) in enumerate(zip(head.linears, head.norms)):
        x = norm(lin(x))
        if i < len(film):
            x = film[i][0] * x + film[i][1]
        x = head.act(x)
    return head.out(x).squeeze(-1)

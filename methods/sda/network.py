"""SDA's local score network (Rozet and Louppe 2023, "Score-based Data Assimilation",
NeurIPS; facts from the reference repository francois-rozet/sda, sda/score.py and sda/nn.py,
summarised in shared/reference/wave3_reference_facts.md).

A trajectory of a Markov chain of order k has a score that decomposes over its Markov
blankets: the score of state i depends on the states i-k..i+k only. So one small network,
the kernel, sees a window of ``2k + 1`` consecutive states and predicts the noise of all of
them; over a whole trajectory the kernel runs on every window, and each state takes its
noise from the window it is the centre of (the first and last k states from the first and
last windows). Trained on short windows, it composes to trajectories of any length.

Names: ``k`` the Markov order, ``W = 2k + 1`` the window, ``D`` the state dimension, ``L``
the trajectory length; tensors (B, L, D) hold B trajectories in standardised units.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class TimeEmbedding(nn.Module):
    """The diffusion time t in [0, 1] as 16 cosines and 16 sines of pi t, 2 pi t, ...,
    16 pi t, then Linear(32, 256)-SiLU-Linear(256, ``features``) (the reference's)."""

    def __init__(self, features: int) -> None:
        super().__init__()
        self.register_buffer("freqs", math.pi * torch.arange(1, 17, dtype=torch.float32))
        self.mlp = nn.Sequential(nn.Linear(32, 256), nn.SiLU(), nn.Linear(256, features))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        angles = self.freqs * t[..., None]
        return self.mlp(torch.cat([angles.cos(), angles.sin()], dim=-1))


class ResidualBlock(nn.Module):
    """x + Linear(SiLU(Linear(LayerNorm(x)))): the reference's ResMLP block (its LayerNorm
    standardises without learned scale or shift)."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.LayerNorm(width, elementwise_affine=False),
            nn.Linear(width, width),
            nn.SiLU(),
            nn.Linear(width, width),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class WindowKernel(nn.Module):
    """The noise of one window: (..., W * D) states and a time embedding -> (..., W * D).
    A ResMLP of ``depth`` blocks of ``width`` features, with a linear map in and out."""

    def __init__(self, features: int, embedding: int, width: int, depth: int) -> None:
        super().__init__()
        self.embedding = TimeEmbedding(embedding)
        self.net = nn.Sequential(
            nn.Linear(features + embedding, width),
            *(ResidualBlock(width) for _ in range(depth)),
            nn.Linear(width, features),
        )

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """``t`` of x's batch shape, or 0-d: one time for every window."""
        emb = self.embedding(t).expand(*x.shape[:-1], -1)
        return self.net(torch.cat([x, emb], dim=-1))


class LocalScore(nn.Module):
    """eps(x, t) for whole trajectories (B, L, D), L >= 2k + 1, from the window kernel.

    Also holds the per-feature standardisation (mean, std) fitted on the training data, so
    a checkpoint carries it."""

    def __init__(self, state_dim: int, order: int, embedding: int, width: int, depth: int) -> None:
        super().__init__()
        self.order = order
        self.state_dim = state_dim
        self.kernel = WindowKernel((2 * order + 1) * state_dim, embedding, width, depth)
        self.register_buffer("feature_mean", torch.zeros(state_dim))
        self.register_buffer("feature_std", torch.ones(state_dim))

    @property
    def window(self) -> int:
        return 2 * self.order + 1

    def window_noise(self, windows: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """The kernel on windows (B, W, D) at times t (B,) or (): the training loss's view."""
        return self.kernel(windows.reshape(windows.shape[0], -1), t).reshape(windows.shape)

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """eps for trajectories x (B, L, D) at one diffusion time t (a 0-d tensor)."""
        k, b, length, d = self.order, *x.shape
        windows = x.unfold(1, self.window, 1)  # (B, L - 2k, D, W)
        windows = windows.transpose(2, 3).reshape(b, length - 2 * k, self.window * d)
        eps = self.kernel(windows, t).reshape(b, length - 2 * k, self.window, d)
        # each state from the window it is the centre of; the k at either end from the
        # first and the last window
        return torch.cat([eps[:, 0, :k], eps[:, :, k], eps[:, -1, k + 1 :]], dim=1)

"""The CSDI denoising network (Tashiro et al. 2021, "CSDI: Conditional Score-based
Diffusion Models for Probabilistic Time Series Imputation", NeurIPS; configuration facts
from the reference repository ermongroup/CSDI, see shared/reference/baseline_sources.md).

Shapes: ``B`` sequences, ``K`` features, ``L`` time positions, ``C`` channels. The input
(B, 2, K, L) holds the conditioning observations and the noisy target; side information
(time embedding, feature embedding, conditional mask) enters every residual block through
a 1x1 convolution. That projection does not change across diffusion steps, so
``condition`` computes it once per window and ``forward`` reuses it (the reference
recomputes it at every step; the result is the same).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from pidm_bench.methods.common.torch_utils import sinusoidal_embedding


def _conv1x1(c_in: int, c_out: int, zero: bool = False) -> nn.Conv1d:
    """A 1x1 convolution, Kaiming-normal initialised as in the reference (or zero)."""
    conv = nn.Conv1d(c_in, c_out, 1)
    if zero:
        nn.init.zeros_(conv.weight)
    else:
        nn.init.kaiming_normal_(conv.weight)
    return conv


def _transformer(channels: int, heads: int, dropout: float) -> nn.TransformerEncoderLayer:
    """One transformer encoder layer: d_model = channels, feed-forward 64, GELU (reference;
    its dropout is torch's default 0.1)."""
    return nn.TransformerEncoderLayer(
        d_model=channels,
        nhead=heads,
        dim_feedforward=64,
        dropout=dropout,
        activation="gelu",
        batch_first=True,
    )


class StepEmbedding(nn.Module):
    """Diffusion-step embedding: sinusoidal of dimension ``dim``, then Linear-SiLU-Linear-SiLU."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim
        self.mlp = nn.Sequential(nn.Linear(dim, dim), nn.SiLU(), nn.Linear(dim, dim), nn.SiLU())

    def forward(self, step: torch.Tensor) -> torch.Tensor:
        return self.mlp(sinusoidal_embedding(step, self.dim))


class ResidualBlock(nn.Module):
    """Step embedding added; transformer over time, then over features; gated activation
    with the side information; output split into residual and skip."""

    def __init__(self, side_dim: int, channels: int, emb_dim: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.step_proj = nn.Linear(emb_dim, channels)
        self.cond_proj = _conv1x1(side_dim, 2 * channels)
        self.mid_proj = _conv1x1(channels, 2 * channels)
        self.out_proj = _conv1x1(channels, 2 * channels)
        self.time_layer = _transformer(channels, heads, dropout)
        self.feature_layer = _transformer(channels, heads, dropout)

    def forward(
        self, x: torch.Tensor, cond: torch.Tensor, emb: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        b, c, k, length = x.shape
        y = x + self.step_proj(emb)[:, :, None, None]
        if length > 1:  # attention along time, per feature
            y = self.time_layer(y.permute(0, 2, 3, 1).reshape(b * k, length, c))
            y = y.reshape(b, k, length, c).permute(0, 3, 1, 2)
        if k > 1:  # attention across features, per time position
            y = self.feature_layer(y.permute(0, 3, 2, 1).reshape(b * length, k, c))
            y = y.reshape(b, length, k, c).permute(0, 3, 2, 1)
        y = self.mid_proj(y.reshape(b, c, k * length)) + cond
        gate, filt = y.chunk(2, dim=1)
        y = self.out_proj(torch.sigmoid(gate) * torch.tanh(filt))
        residual, skip = y.chunk(2, dim=1)
        return (x + residual.reshape(x.shape)) / math.sqrt(2.0), skip


class CSDINet(nn.Module):
    """Predicts the noise on the target entries from (conditioning, noisy target, step).

    Also holds the per-feature standardisation (mean, std) fitted on the training data, so a
    checkpoint carries it.
    """

    def __init__(
        self,
        n_features: int,
        channels: int,
        layers: int,
        heads: int,
        step_emb: int,
        time_emb: int,
        feature_emb: int,
        dropout: float = 0.1,
    ) -> None:
        super().__init__()
        self.time_emb = time_emb
        self.register_buffer("feature_mean", torch.zeros(n_features))
        self.register_buffer("feature_std", torch.ones(n_features))
        self.feature_embedding = nn.Embedding(n_features, feature_emb)
        side_dim = time_emb + feature_emb + 1
        self.step_embedding = StepEmbedding(step_emb)
        self.input_proj = _conv1x1(2, channels)
        self.blocks = nn.ModuleList(
            ResidualBlock(side_dim, channels, step_emb, heads, dropout) for _ in range(layers)
        )
        self.head = nn.Sequential(_conv1x1(channels, channels), nn.ReLU(), _conv1x1(channels, 1, zero=True))

    def condition(self, cond_mask: torch.Tensor) -> list[torch.Tensor]:
        """Per-block projections (B, 2C, K*L) of the side information of ``cond_mask`` (B, K, L):
        sinusoidal time embedding of the positions 0..L-1, feature embedding, the mask."""
        b, k, length = cond_mask.shape
        positions = torch.arange(length, device=cond_mask.device)
        t_emb = sinusoidal_embedding(positions, self.time_emb).T[None, :, None, :].expand(b, -1, k, -1)
        f_emb = self.feature_embedding.weight.T[None, :, :, None].expand(b, -1, -1, length)
        side = torch.cat([t_emb, f_emb, cond_mask[:, None].to(t_emb.dtype)], dim=1).reshape(b, -1, k * length)
        return [block.cond_proj(side) for block in self.blocks]

    def forward(self, x: torch.Tensor, step: torch.Tensor, cond: list[torch.Tensor]) -> torch.Tensor:
        """``x`` (B, 2, K, L), ``step`` (B,) integer diffusion steps -> noise estimate (B, K, L)."""
        b, _, k, length = x.shape
        h = torch.relu(self.input_proj(x.reshape(b, 2, k * length))).reshape(b, -1, k, length)
        emb = self.step_embedding(step)
        skips = 0.0
        for block, c in zip(self.blocks, cond, strict=True):
            h, skip = block(h, c, emb)
            skips = skips + skip
        out = self.head(skips / math.sqrt(len(self.blocks)))
        return out.reshape(b, k, length)

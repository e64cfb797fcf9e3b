"""The 1D temporal U-Net of PIDM-DP (paper section 4.3; layout facts from the paper's code,
shared/reference/paper_code_facts.md).

The network sees only the noisy joint tensor ``Z_t`` (B, C, L), C = D_s + D_p (state
channels and parameter channels broadcast over time), and the diffusion step ``t``; it
predicts the noise ``eps``. Observations never enter the network: they act only
through guidance.

Layout, for encoder widths (w0, w1, w2) (paper: 64/128/256, about 2.9M parameters):
input conv C -> w0; three encoder stages of ``blocks`` ResBlocks each, the stage output
kept as a skip and followed by 2x average pooling (1000 -> 500 -> 250 -> 125); a
bottleneck ResBlock / self-attention / ResBlock at w2; a decoder that, deepest level
first, upsamples linearly to the skip's length, merges the skip (``skip="add"``, the
paper's text, or ``"concat"``, the paper's code) and runs 2, 2, 1 ResBlocks narrowing
to w1, w0, w0; a final 1x1 convolution to C channels.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from pidm_bench.methods.common.torch_utils import sinusoidal_embedding

GROUPS = 8  # GroupNorm groups (paper code: GroupNorm(8))


def _norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(GROUPS, channels), channels)


def halve(x: torch.Tensor) -> torch.Tensor:
    """2x average pooling over time (the last dimension; an odd last step is dropped, as
    ``F.avg_pool1d(x, 2)`` drops it), as (even + odd) * 0.5: the same float operations
    and so bit for bit the same values and gradients, but on one CPU thread about 4x
    faster than avg_pool1d's kernel, which took 5% of a sampler step."""
    even = x[..., : x.shape[-1] - x.shape[-1] % 2 : 2]
    return (even + x[..., 1::2]) * 0.5


class ResBlock1D(nn.Module):
    """conv(k3) -> GroupNorm -> SiLU, plus a per-block projection of the time embedding
    (a learned bias), conv(k3) -> GroupNorm -> SiLU, plus a residual (1x1 conv when the
    width changes)."""

    def __init__(self, c_in: int, c_out: int, time_dim: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv1d(c_in, c_out, 3, padding=1)
        self.norm1 = _norm(c_out)
        self.time = nn.Linear(time_dim, c_out)
        self.conv2 = nn.Conv1d(c_out, c_out, 3, padding=1)
        self.norm2 = _norm(c_out)
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        h = F.silu(self.norm1(self.conv1(x))) + self.time(emb)[:, :, None]
        h = F.silu(self.norm2(self.conv2(h)))
        return h + self.skip(x)


class SelfAttention1D(nn.Module):
    """Pre-LayerNorm multi-head self-attention over time with a residual connection."""

    def __init__(self, channels: int, heads: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(channels)
        self.attn = nn.MultiheadAttention(channels, heads, batch_first=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.norm(x.transpose(1, 2))
        h, _ = self.attn(h, h, h, need_weights=False)
        return x + h.transpose(1, 2)


class UNet1D(nn.Module):
    """eps_theta(Z_t, t): the temporal U-Net. ``t`` holds integer diffusion steps (B,)."""

    def __init__(
        self,
        channels: int,
        widths: Sequence[int] = (64, 128, 256),
        time_dim: int = 128,
        blocks: int = 2,
        heads: int = 4,
        skip: str = "add",
        decoder_blocks: Sequence[int] = (2, 2, 1),
    ) -> None:
        super().__init__()
        if skip not in ("add", "concat"):
            raise ValueError(f"skip must be 'add' or 'concat', not {skip!r}")
        widths = tuple(int(w) for w in widths)
        self.time_dim, self.skip_mode = time_dim, skip
        self.time_mlp = nn.Sequential(
            nn.Linear(time_dim, 4 * time_dim), nn.SiLU(), nn.Linear(4 * time_dim, time_dim)
        )
        self.inp = nn.Conv1d(channels, widths[0], 3, padding=1)
        self.encoder = nn.ModuleList()
        c = widths[0]
        for w in widths:
            stage = nn.ModuleList()
            for _ in range(blocks):
                stage.append(ResBlock1D(c, w, time_dim))
                c = w
            self.encoder.append(stage)
        self.mid1 = ResBlock1D(c, c, time_dim)
        self.attn = SelfAttention1D(c, heads)
        self.mid2 = ResBlock1D(c, c, time_dim)
        # Decoder, deepest level first: level i merges the skip of width widths[i] and
        # narrows to widths[i - 1] (widths[0] at the top).
        self.decoder = nn.ModuleList()
        for level, n_blocks in zip(reversed(range(len(widths))), decoder_blocks, strict=True):
            out = widths[max(level - 1, 0)]
            c_in = c + widths[level] if skip == "concat" else c
            if skip == "add" and c != widths[level]:
                raise ValueError("additive skips need the upsampled width to equal the skip width")
            stage = nn.ModuleList()
            for _ in range(n_blocks):
                stage.append(ResBlock1D(c_in, out, time_dim))
                c_in = out
            c = out
            self.decoder.append(stage)
        self.out = nn.Conv1d(c, channels, 1)

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        emb = self.time_mlp(sinusoidal_embedding(t, self.time_dim).to(x.dtype))
        h = self.inp(x)
        skips = []
        for stage in self.encoder:
            for block in stage:
                h = block(h, emb)
            skips.append(h)
            h = halve(h)
        h = self.mid2(self.attn(self.mid1(h, emb)), emb)
        for stage in self.decoder:
            s = skips.pop()
            h = F.interpolate(h, size=s.shape[-1], mode="linear", align_corners=False)
            h = torch.cat([h, s], dim=1) if self.skip_mode == "concat" else h + s
            for block in stage:
                h = block(h, emb)
        return self.out(h)

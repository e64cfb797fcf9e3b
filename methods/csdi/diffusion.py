"""CSDI's diffusion: the quadratic noise schedule, the "random" training masks, the
noise-prediction loss on the target entries, ancestral (or strided) sampling conditioned
on the observations, and the overlapping windows a long sequence is imputed in.

Names: ``beta_t`` the noise schedule, ``alpha_t = 1 - beta_t``, ``abar_t`` the cumulative
product of the alphas, ``T`` the number of diffusion steps; tensors (B, K, L) are B
sequences of K features and L time positions in standardised units.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from pidm_bench.methods.csdi.model import CSDINet
from pidm_bench.methods.pidm_dp.diffusion import ddim_update, strided_steps


class QuadSchedule:
    """The reference's "quad" schedule: ``beta = linspace(sqrt(b0), sqrt(b1), T) ** 2``."""

    def __init__(self, beta_start: float, beta_end: float, steps: int, device: str = "cpu") -> None:
        self.steps = steps
        self.betas = torch.linspace(beta_start**0.5, beta_end**0.5, steps, dtype=torch.float64) ** 2
        self.alphas = 1.0 - self.betas
        self.alpha_bars = torch.cumprod(self.alphas, dim=0)
        self.betas, self.alphas, self.alpha_bars = (
            v.float().to(device) for v in (self.betas, self.alphas, self.alpha_bars)
        )


def random_cond_mask(
    shape: tuple[int, int, int], generator: torch.Generator, device: str = "cpu"
) -> torch.Tensor:
    """The reference's "random" strategy on fully observed data: per sequence draw a ratio
    uniformly in [0, 1] and hide that share of the entries (the targets); True = conditioned."""
    b = shape[0]
    scores = torch.rand(shape, generator=generator, device=device).reshape(b, -1)
    hidden = torch.round(torch.rand(b, generator=generator, device=device) * scores.shape[1])
    ranks = scores.argsort(dim=1, descending=True).argsort(dim=1)
    return (ranks >= hidden[:, None]).reshape(shape)


def protocol_cond_mask(
    shape: tuple[int, int, int], density: float, generator: torch.Generator, device: str = "cpu"
) -> torch.Tensor:
    """The benchmark's pattern (whole time positions observed, ``density`` of them, without
    replacement), the analogue of the reference's "historical" masks."""
    b, k, length = shape
    n_obs = max(1, int(round(density * length)))
    ranks = torch.rand(b, length, generator=generator, device=device).argsort(dim=1).argsort(dim=1)
    return (ranks < n_obs)[:, None, :].expand(b, k, length)


def noise_loss(
    net: CSDINet,
    schedule: QuadSchedule,
    target: torch.Tensor,
    cond_values: torch.Tensor,
    cond_mask: torch.Tensor,
    generator: torch.Generator,
) -> torch.Tensor:
    """Mean squared error of the predicted noise over the target (non-conditioned) entries,
    at a uniformly drawn diffusion step per sequence."""
    b = target.shape[0]
    step = torch.randint(0, schedule.steps, (b,), generator=generator, device=target.device)
    abar = schedule.alpha_bars[step][:, None, None]
    eps = torch.randn(target.shape, generator=generator, device=target.device)
    noisy = abar.sqrt() * target + (1.0 - abar).sqrt() * eps
    cond = cond_mask.to(target.dtype)
    x = torch.stack([cond * cond_values, (1.0 - cond) * noisy], dim=1)
    pred = net(x, step, net.condition(cond_mask))
    weight = 1.0 - cond
    return ((eps - pred) ** 2 * weight).sum() / weight.sum().clamp_min(1.0)


def sample(
    net: CSDINet,
    schedule: QuadSchedule,
    cond_values: torch.Tensor,
    cond_mask: torch.Tensor,
    draw_noise: Callable[[], torch.Tensor],
    chunk: int,
    n_steps: int | None = None,
) -> torch.Tensor:
    """Reverse sampling from ``T-1`` down to the clean end, the observations as conditioning
    at every step. ``n_steps`` None visits every step (the reference's ancestral sampler);
    fewer visit that many evenly spaced steps with the DDIM-type update at eta = 1, the
    ancestral step over each stride (the same sampler when ``n_steps`` = T). ``draw_noise()``
    returns the next Gaussian draw for all B sequences (the caller owns the per-trial
    generators); the network is run on ``chunk`` sequences at a time. Returns (B, K, L), the
    conditioned entries left as sampled (the caller substitutes the observations)."""
    cond = cond_mask.to(cond_values.dtype)
    conds = [net.condition(cond_mask[i : i + chunk]) for i in range(0, len(cond_mask), chunk)]
    times = strided_steps(schedule.steps, schedule.steps if n_steps is None else n_steps)
    x = draw_noise()
    for t, s in zip(times, [*times[1:], -1], strict=True):
        inputs = torch.stack([cond * cond_values, (1.0 - cond) * x], dim=1)
        eps = torch.cat(
            [
                net(inputs[i : i + chunk], torch.full((len(c[0]),), t, device=x.device), c)
                for i, c in zip(range(0, len(x), chunk), conds, strict=True)
            ]
        )
        abar_t = float(schedule.alpha_bars[t])
        abar_s = 1.0 if s < 0 else float(schedule.alpha_bars[s])
        x0_hat = (x - (1.0 - abar_t) ** 0.5 * eps) / abar_t**0.5
        x = ddim_update(x, x0_hat, abar_t, abar_s, draw_noise() if s >= 0 else torch.zeros_like(x), 1.0)
    return x


def window_starts(length: int, window: int, stride: int) -> np.ndarray:
    """Start positions of windows of ``window`` steps every ``stride`` steps covering
    ``length``, the last one flush with the end."""
    if window >= length:
        return np.array([0])
    starts = list(range(0, length - window + 1, stride))
    if starts[-1] != length - window:
        starts.append(length - window)
    return np.array(starts)


def window_owner(length: int, window: int, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each time index, the window whose centre is nearest among those covering it, and
    the index's position inside that window: overlapping windows are stitched by their
    central parts, where each has context on both sides."""
    t = np.arange(length)
    covers = (t[:, None] >= starts[None]) & (t[:, None] < starts[None] + window)
    distance = np.where(covers, np.abs(t[:, None] - (starts[None] + (window - 1) / 2)), np.inf)
    owner = distance.argmin(axis=1)
    return owner, t - starts[owner]

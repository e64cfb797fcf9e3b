"""SDA's diffusion and posterior sampling (Rozet and Louppe 2023; the reference's
sda/score.py: ``VPSDE``, ``GaussianScore``, ``VPSDE.sample``).

The variance-preserving SDE with the cosine schedule: x(t) = mu(t) x + sigma(t) eps with
mu(t) = cos(acos(sqrt(eta)) t)^2 and sigma(t)^2 = 1 - mu(t)^2 + eta^2, t in [0, 1]
(``eta`` keeps both ends finite). The network predicts eps, i.e. -sigma(t) times the score.

The posterior score adds the likelihood's: with x0_hat = (x - sigma eps) / mu Tweedie's
estimate of the clean trajectory, log p(y | x(t)) is approximated by the Gaussian
N(y | A x0_hat, Sigma_y + gamma (sigma / mu)^2 I), whose gradient through the network (torch
autograd) is the likelihood score; ``gamma`` widens it where x0_hat is still uncertain
(the reference: 1e-2 by default, 3e-2 on Lorenz-63).

Sampling: the exponential (DDIM-type) predictor from t to t - dt, then ``corrections``
Langevin corrector steps of size ``tau`` / mean(eps^2) each (the reference's
predictor-corrector).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch

from pidm_bench.methods.sda.network import LocalScore


@dataclass(frozen=True)
class CosineVP:
    """The schedule mu(t), sigma(t) of the VP SDE with SDA's cosine alpha."""

    eta: float = 1e-3

    def mu(self, t: torch.Tensor) -> torch.Tensor:
        return torch.cos(math.acos(math.sqrt(self.eta)) * t) ** 2

    def sigma(self, t: torch.Tensor) -> torch.Tensor:
        return (1 - self.mu(t) ** 2 + self.eta**2).sqrt()


def denoising_loss(
    score: LocalScore, schedule: CosineVP, windows: torch.Tensor, generator: torch.Generator
) -> torch.Tensor:
    """Denoising score matching on clean windows (B, W, D): the mean squared error of the
    predicted noise at a uniform diffusion time per window."""
    b = windows.shape[0]
    t = torch.rand(b, generator=generator, device=windows.device)
    eps = torch.randn(windows.shape, generator=generator, device=windows.device)
    mu, sigma = schedule.mu(t)[:, None, None], schedule.sigma(t)[:, None, None]
    return (score.window_noise(mu * windows + sigma * eps, t) - eps).square().mean()


@dataclass
class GaussianObservations:
    """y = A x + noise at the observed entries: ``values`` (B, L, D) (0 where unobserved),
    ``mask`` (B, L, D) float 1 where observed, ``std`` the noise std per feature (D,), all
    in the score network's standardised units; ``gamma`` the reference's variance
    inflation."""

    values: torch.Tensor
    mask: torch.Tensor
    std: torch.Tensor
    gamma: float

    def posterior_eps(
        self, score: LocalScore, schedule: CosineVP, x: torch.Tensor, t: torch.Tensor
    ) -> torch.Tensor:
        """eps - sigma(t) * grad log p(y | x0_hat(x)): -sigma(t) times the posterior score."""
        mu, sigma = schedule.mu(t), schedule.sigma(t)
        with torch.enable_grad():
            x = x.detach().requires_grad_(True)
            eps = score(x, t)
            x0_hat = (x - sigma * eps) / mu
            variance = self.std**2 + self.gamma * (sigma / mu) ** 2
            log_p = -0.5 * (self.mask * (self.values - x0_hat) ** 2 / variance).sum()
            (grad,) = torch.autograd.grad(log_p, x)
        return eps.detach() - sigma * grad


def sample_posterior(
    score: LocalScore,
    schedule: CosineVP,
    observations: GaussianObservations,
    draw_noise: Callable[[], torch.Tensor],
    steps: int,
    corrections: int,
    tau: float,
) -> torch.Tensor:
    """Trajectories (B, L, D) from the posterior given ``observations``, integrating from
    t = 1 to 0 in ``steps`` steps; ``draw_noise()`` returns the next Gaussian draw (B, L, D)
    (the caller owns the per-trial generators)."""
    x = draw_noise()
    times = torch.linspace(1.0, 0.0, steps + 1, device=x.device)
    for t, s in zip(times[:-1], times[1:], strict=True):
        ratio = schedule.mu(s) / schedule.mu(t)
        eps = observations.posterior_eps(score, schedule, x, t)
        x = ratio * x + (schedule.sigma(s) - ratio * schedule.sigma(t)) * eps
        for _ in range(corrections):
            eps = observations.posterior_eps(score, schedule, x, s)
            delta = tau / eps.square().mean(dim=(1, 2), keepdim=True)
            x = x - (delta * eps + torch.sqrt(2 * delta) * draw_noise()) * schedule.sigma(s)
    return x

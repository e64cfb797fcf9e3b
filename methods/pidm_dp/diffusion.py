"""The DDPM of PIDM-DP (paper section 2.2, eqs. q_sample, ddpm_loss, reverse_step, x0hat):
a linear beta schedule, the forward marginal, the x0 prediction with clamping, and two
reverse steps, the full T-step DDPM step and a strided (DDIM-type, Song et al. 2021)
step that jumps between any two steps t > s.

Names: ``beta_t`` the noise schedule, ``alpha_t = 1 - beta_t``, ``abar_t`` the cumulative
product of alpha; steps are indexed 0..T-1 (the paper's t = 1..T), as the network sees them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class Schedule:
    """Linear betas from ``beta_start`` to ``beta_end`` over ``T`` steps (paper: 1e-4, 0.02, 1000)."""

    T: int = 1000
    beta_start: float = 1e-4
    beta_end: float = 0.02

    @property
    def betas(self) -> torch.Tensor:
        return torch.linspace(self.beta_start, self.beta_end, self.T, dtype=torch.float64)

    @property
    def abar(self) -> torch.Tensor:
        return torch.cumprod(1.0 - self.betas, dim=0)

    def coefficient(self, name: str, t: int) -> float:
        """beta, alpha or abar at step ``t`` (abar of step -1 is 1: the clean data)."""
        if name == "abar":
            return 1.0 if t < 0 else float(self.abar[t])
        beta = float(self.betas[t])
        return beta if name == "beta" else 1.0 - beta

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) eps, ``t`` (B,) integer steps."""
        abar = self.abar.to(x0.device, x0.dtype)[t][:, None, None]
        return abar.sqrt() * x0 + (1.0 - abar).sqrt() * noise


def predict_x0(x_t: torch.Tensor, eps: torch.Tensor, abar_t: float, clamp: float | None) -> torch.Tensor:
    """x0-hat = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t), clamped to +-``clamp``
    (paper eq. x0hat: 3 in normalised units, against blow-ups at the first steps)."""
    x0 = (x_t - (1.0 - abar_t) ** 0.5 * eps) / abar_t**0.5
    return x0 if clamp is None else x0.clamp(-clamp, clamp)


def ddpm_step(
    schedule: Schedule,
    x_t: torch.Tensor,
    eps: torch.Tensor,
    x0_hat: torch.Tensor,
    t: int,
    noise: torch.Tensor,
    mode: str = "text",
) -> torch.Tensor:
    """One ancestral DDPM step t -> t-1.

    ``mode="text"`` is the paper's eq. reverse_step: mean from ``eps``, variance beta_t.
    ``mode="code"`` is what the paper's code does: the posterior mean of q(x_{t-1} | x_t,
    x0-hat) from the *clamped* x0-hat, and the posterior variance. No noise at t = 0.
    """
    beta, alpha = schedule.coefficient("beta", t), schedule.coefficient("alpha", t)
    abar, abar_prev = schedule.coefficient("abar", t), schedule.coefficient("abar", t - 1)
    if mode == "text":
        mean = (x_t - beta / (1.0 - abar) ** 0.5 * eps) / alpha**0.5
        var = beta
    elif mode == "code":
        mean = (abar_prev**0.5 * beta * x0_hat + alpha**0.5 * (1.0 - abar_prev) * x_t) / (1.0 - abar)
        var = beta * (1.0 - abar_prev) / (1.0 - abar)
    else:
        raise ValueError(f"ddpm step mode must be 'text' or 'code', not {mode!r}")
    return mean if t == 0 else mean + var**0.5 * noise


def strided_step(
    schedule: Schedule,
    x_t: torch.Tensor,
    x0_hat: torch.Tensor,
    t: int,
    s: int,
    noise: torch.Tensor,
    eta: float,
) -> torch.Tensor:
    """One DDIM-type step from t to s < t (s = -1: the clean end) through the clamped x0-hat.

    eps is re-derived from the clamped x0-hat so that the step stays consistent with it;
    ``eta`` = 0 is deterministic DDIM, 1 is the ancestral DDPM posterior over the stride.
    """
    abar_t, abar_s = schedule.coefficient("abar", t), schedule.coefficient("abar", s)
    return ddim_update(x_t, x0_hat, abar_t, abar_s, noise, eta)


def ddim_update(
    x_t: torch.Tensor, x0_hat: torch.Tensor, abar_t: float, abar_s: float, noise: torch.Tensor, eta: float
) -> torch.Tensor:
    """The DDIM-type update (Song et al. 2021) from a step with cumulative alpha ``abar_t`` to
    one with ``abar_s`` through ``x0_hat``, for any schedule (CSDI's strided sampler uses it
    too). eps is re-derived from ``x0_hat``; ``eta`` = 1 over consecutive steps is the
    ancestral DDPM step, and ``abar_s`` = 1 (the clean end) returns ``x0_hat``."""
    eps = (x_t - abar_t**0.5 * x0_hat) / (1.0 - abar_t) ** 0.5
    sigma = eta * ((1.0 - abar_s) / (1.0 - abar_t) * (1.0 - abar_t / abar_s)) ** 0.5
    direction = max(1.0 - abar_s - sigma**2, 0.0) ** 0.5
    return abar_s**0.5 * x0_hat + direction * eps + sigma * noise


def strided_steps(T: int, n_steps: int) -> list[int]:
    """``n_steps`` evenly spaced steps from T-1 down to 0 (the DDIM sub-sequence)."""
    n_steps = max(1, min(n_steps, T))
    steps = torch.linspace(T - 1, 0, n_steps).round().long().tolist()
    return sorted(set(steps), reverse=True)

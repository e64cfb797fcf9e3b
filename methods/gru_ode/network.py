"""The GRU-ODE-Bayes network (De Brouwer et al. 2019); see methods.gru_ode.method."""

from __future__ import annotations

import math

import torch
from torch import nn

_LOG_2PI = math.log(2.0 * math.pi)


class GRUODEBayes(nn.Module):
    """The GRU-ODE-Bayes network for ``dim`` features (see the module docstring)."""

    def __init__(
        self, dim: int, hidden: int, p_hidden: int, prep_hidden: int, dt: float, obs_std: float, mixing: float
    ) -> None:
        super().__init__()
        self.dim, self.dt, self.obs_std, self.mixing = dim, dt, obs_std, mixing
        self.h0 = nn.Parameter(torch.zeros(hidden))
        self.ode_r = nn.Linear(hidden, hidden, bias=False)
        self.ode_z = nn.Linear(hidden, hidden, bias=False)
        self.ode_h = nn.Linear(hidden, hidden, bias=False)
        self.readout = nn.Sequential(nn.Linear(hidden, p_hidden), nn.ReLU(), nn.Linear(p_hidden, 2 * dim))
        self.prep_w = nn.Parameter(math.sqrt(2.0 / (4 + prep_hidden)) * torch.randn(dim, 4, prep_hidden))
        self.prep_b = nn.Parameter(torch.full((dim, prep_hidden), 0.1))
        self.jump_cell = nn.GRUCell(prep_hidden * dim, hidden)
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.xavier_uniform_(module.weight)
                if module.bias is not None:
                    nn.init.constant_(module.bias, 0.05)

    def _dh(self, h: torch.Tensor) -> torch.Tensor:
        r = torch.sigmoid(self.ode_r(h))
        z = torch.sigmoid(self.ode_z(h))
        u = torch.tanh(self.ode_h(r * h))
        return (1.0 - z) * (u - h)

    def _jump(
        self, h: torch.Tensor, x: torch.Tensor, mean: torch.Tensor, logvar: torch.Tensor, m: torch.Tensor
    ) -> torch.Tensor:
        """The Bayesian jump at observed entries ``m`` (B, D): the per-feature preparation of
        the unobserved features is zeroed, as in GRU-ODE-Bayes."""
        error = (x - mean) * torch.exp(-0.5 * logvar)
        stacked = torch.stack([x, mean, logvar, error], dim=-1)  # (B, D, 4)
        prep = torch.relu(torch.einsum("bdk,dkp->bdp", stacked, self.prep_w) + self.prep_b)
        prep = prep * m[:, :, None]
        return self.jump_cell(prep.flatten(1), h)

    def forward(self, y: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Filter the observations ``y`` (B, L, D, zero where unobserved) with ``mask``: (B, L)
        bool for whole observed steps, or (B, L, D) for observed entries (partial
        observation). Returns the post-jump readout means (B, L, D) and the loss per
        observed entry (NLL before the jumps + mixing * KL after them)."""
        n_trials, n_steps, _ = y.shape
        h = self.h0.expand(n_trials, -1)
        entries = (mask[..., None].expand_as(y) if mask.dim() == 2 else mask).to(y.dtype)
        steps = entries.amax(dim=-1) > 0
        nll, kl, means = y.new_zeros(()), y.new_zeros(()), []
        for t in range(n_steps):
            mean, logvar = self.readout(h).chunk(2, dim=-1)
            if bool(steps[:, t].any()):
                m, x = entries[:, t], y[:, t]
                nll = nll + (0.5 * ((x - mean) ** 2 * torch.exp(-logvar) + logvar + _LOG_2PI) * m).sum()
                h = torch.where(steps[:, t, None], self._jump(h, x, mean, logvar, m), h)
                mean, logvar = self.readout(h).chunk(2, dim=-1)
                kl = kl + (_gaussian_kl(mean, logvar, x, self.obs_std) * m).sum()
            means.append(mean)
            h = h + self.dt * self._dh(h)
        n_obs = entries.sum().clamp_min(1.0)
        return torch.stack(means, dim=1), (nll + self.mixing * kl) / n_obs


def _gaussian_kl(mean: torch.Tensor, logvar: torch.Tensor, target: torch.Tensor, std: float) -> torch.Tensor:
    """KL( N(mean, exp(logvar)) || N(target, std^2) ) per entry."""
    return math.log(std) - 0.5 * logvar + (torch.exp(logvar) + (mean - target) ** 2) / (2 * std**2) - 0.5

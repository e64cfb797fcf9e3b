"""The PIDM-DP guidance loss and the safe clipped gradient (paper sections 4.4-4.6).

For a predicted clean joint tensor ``x0_hat`` (B, C, L) in normalised units, C = D_s + D_p:

* physics (eq. phy_loss): denormalise; pool the parameter channels over time (eq.
  pooling, ``p_pooled``); advance every state ``s_k`` by one Dormand-Prince step of dt
  with ``p_pooled``, all trials and time indices at once; ``L_phy = log(1 + MSE)`` between
  the advanced states and ``s_{k+1}``, in physical units;
* data (eq. data_loss): squared misfit between the state channels and the normalised
  observations ``y`` at the observed indices; ``reduction="time"`` is the text's
  ``1/|O| sum_k ||x_k - y_k||^2``, ``"entry"`` the code's mean over observed entries;
* total (eq. total_loss): ``w_data L_data + lambda(t) L_phy`` with the linear schedule
  ``lambda(t) = lambda_base (1 - t/T)`` (eq. scheduled_guidance).

Every loss is per trial (B,), and the gradient is clipped per trial (eq. safe_grad:
``g / (|g| + eps) min(|g|, g_thresh)``, zero where ``L_phy > cutoff``), so trials never
interact through the batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pidm_bench.data.normalisation import Normalisation
from pidm_bench.methods.common.residual import physics_residual
from pidm_bench.systems import System

SAFE_EPS = 1e-8  # the eps of eq. safe_grad


def split_joint(
    x: torch.Tensor, state_dim: int, normalisation: Normalisation
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Physical states (B, L, D_s), per-step parameters (B, L, P) and pooled parameters
    (B, P) of a normalised joint tensor ``x`` (B, C, L)."""
    states = normalisation.denormalise_states(x[:, :state_dim].transpose(1, 2))
    per_step = normalisation.denormalise_params(x[:, state_dim:].transpose(1, 2))
    return states, per_step, per_step.mean(dim=1)


@dataclass
class GuidanceLoss:
    """The observations of a batch and the weights of eq. total_loss.

    ``y`` (B, D_s, L) normalised observations with zeros where unobserved, ``mask``
    (B, D_s, L) 1.0 at every observed entry (all channels of an observed step, or only the
    observed channels under partial observation); ``w_data`` (paper 150), ``reduction`` of
    the data term.
    """

    system: System
    normalisation: Normalisation
    dt: float
    y: torch.Tensor
    mask: torch.Tensor
    w_data: float = 150.0
    reduction: str = "time"

    @classmethod
    def from_observations(
        cls,
        system: System,
        normalisation: Normalisation,
        dt: float,
        y_norm: np.ndarray,
        mask: np.ndarray,
        w_data: float = 150.0,
        reduction: str = "time",
        dtype: torch.dtype = torch.float32,
        device: str = "cpu",
    ) -> GuidanceLoss:
        """From a batch's ``y_norm`` (B, L, D_s, NaN where unobserved) and ``mask`` (B, L):
        an entry is observed where its step is and its value is finite (a channel a partial
        protocol leaves out is NaN)."""
        if reduction not in ("time", "entry"):
            raise ValueError(f"data reduction must be 'time' or 'entry', not {reduction!r}")
        y = torch.as_tensor(np.nan_to_num(y_norm, nan=0.0), dtype=dtype, device=device).transpose(1, 2)
        observed = np.asarray(mask, dtype=bool)[:, :, None] & np.isfinite(y_norm)
        m = torch.as_tensor(observed, dtype=dtype, device=device).transpose(1, 2)
        return cls(system, normalisation, dt, y, m, w_data, reduction)

    def data(self, x0_hat: torch.Tensor) -> torch.Tensor:
        """L_data per trial (B,) of the state channels of ``x0_hat``: the squared misfit over
        the observed entries, divided by the number of observed steps (``time``) or entries
        (``entry``); on full observation an observed step has all D_s entries, as in the paper."""
        d = self.y.shape[1]
        sq = ((x0_hat[:, :d] - self.y) ** 2 * self.mask).sum(dim=(1, 2))
        if self.reduction == "time":
            return sq / (self.mask.amax(dim=1).sum(dim=1)).clamp(min=1.0)
        return sq / self.mask.sum(dim=(1, 2)).clamp(min=1.0)

    def physics(self, x0_hat: torch.Tensor) -> torch.Tensor:
        """L_phy = log(1 + MSE) per trial (B,)."""
        states, _, pooled = split_joint(x0_hat, self.y.shape[1], self.normalisation)
        return torch.log1p(physics_residual(states, pooled, self.system, self.dt))

    def total(self, x0_hat: torch.Tensor, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
        """(L_total, L_phy), each (B,); the physics term is skipped (zeros) when ``lam`` is 0."""
        l_phy = self.physics(x0_hat) if lam > 0 else torch.zeros(len(x0_hat), device=x0_hat.device)
        return self.w_data * self.data(x0_hat) + lam * l_phy, l_phy


def physics_weight(lambda_base: float, t: int, T: int) -> float:
    """lambda(t) = lambda_base (1 - t/T), t the 0-based step: ~0 at peak noise, full at the end."""
    return lambda_base * (1.0 - t / T)


def safe_gradient(g: torch.Tensor, threshold: float) -> torch.Tensor:
    """Clip each trial's gradient to norm ``threshold``: g / (|g| + eps) min(|g|, threshold).

    The norm is over one trial's whole tensor (all but the first dimension)."""
    norm = g.flatten(1).norm(dim=1).view(-1, *([1] * (g.dim() - 1)))
    return g / (norm + SAFE_EPS) * norm.clamp(max=threshold)

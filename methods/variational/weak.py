"""The weak-constraint 4D-Var cost of a whole window, trajectory and parameters together.

For one trial, with the states ``x`` (L, D) and parameters ``theta`` (P) as the unknowns,
both in the benchmark's normalised units (the training min/max mapped to [-1, 1], so every
channel and parameter is of order one and the problem is better conditioned than in
physical units, where Lorenz-63's z is twice x and Lorenz-96's forcing is 8)::

    J = 1/2 sum_obs ((x_k,d - y_k,d) / sigma)^2                          observations
      + 1/2 sum_k sum_d (r_k,d / (s_d q))^2                              model error
      + 1/2 sum_p ((theta_p - m_p) / (f w_p))^2                          parameter prior

``sigma`` is the protocol's observation noise (``ObservationBatch.noise_std_norm``), the sum
runs over the observed entries; ``r_k = DP5(x_k; theta) - x_{k+1}`` is the one-step residual
of PIDM-DP's physics guidance (``methods.common.residual``), in physical units, divided by
the channel's half-width ``s_d`` (so it is the residual in normalised units) and by the
model-error std ``q`` (normalised units per step, the method's main knob; ``1 / q^2`` is the
model-error weight); ``m`` and ``w`` are the midpoint and width of the system's training
parameter range and ``f`` the prior's width factor (enkf-aug's 0.3: the same prior belief).
With q -> 0 the cost becomes strong-constraint 4D-Var; the method docstring says why it
stops short of that.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pidm_bench.data.normalisation import Normalisation
from pidm_bench.methods.common.residual import one_step_residual
from pidm_bench.systems import System


@dataclass
class WeakConstraintCost:
    """The cost of B trials (rows), each row of the unknowns ``z`` (B, L D + P) holding the
    normalised states (time-major) then the normalised parameters. ``y`` (B, L, D)
    normalised observations (0 where unobserved), ``observed`` (B, L, D) 1.0 at each
    observed entry; ``prior_mean`` / ``prior_std`` (P,) in physical units."""

    system: System
    normalisation: Normalisation
    dt: float
    y: torch.Tensor
    observed: torch.Tensor
    noise_std: float
    model_error_std: float
    prior_mean: torch.Tensor
    prior_std: torch.Tensor
    # hold the parameters where they are (their gradient zeroed): the early continuation
    # stages fit the trajectory to the data under the initial parameters first
    freeze_params: bool = False

    @classmethod
    def from_batch(
        cls,
        system: System,
        normalisation: Normalisation,
        dt: float,
        y_norm: np.ndarray,
        mask: np.ndarray,
        noise_std_norm: float,
        model_error_std: float,
        prior_width: float,
        dtype: torch.dtype = torch.float64,
    ) -> WeakConstraintCost:
        """From a batch's ``y_norm`` (B, L, D, NaN where unobserved) and ``mask`` (B, L): an
        entry is observed where its step is and its value is finite."""
        observed = np.asarray(mask, dtype=bool)[:, :, None] & np.isfinite(y_norm)
        ranges = system.ranges("train")
        return cls(
            system,
            normalisation,
            dt,
            torch.as_tensor(np.where(observed, y_norm, 0.0), dtype=dtype),
            torch.as_tensor(observed, dtype=dtype),
            float(noise_std_norm),
            float(model_error_std),
            torch.as_tensor(ranges.mean(axis=1), dtype=dtype),
            torch.as_tensor(prior_width * (ranges[:, 1] - ranges[:, 0]), dtype=dtype),
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(L, D) of one trial's states."""
        return self.y.shape[1], self.y.shape[2]

    def split(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised states (B, L, D) and parameters (B, P) of ``z``."""
        length, dim = self.shape
        return z[:, : length * dim].reshape(len(z), length, dim), z[:, length * dim :]

    def physical(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Physical states (B, L, D) and parameters (B, P) of ``z``."""
        x, theta = self.split(z)
        return self.normalisation.denormalise_states(x), self.normalisation.denormalise_params(theta)

    def terms(self, z: torch.Tensor, rows: torch.Tensor) -> dict[str, torch.Tensor]:
        """The three terms of J (each (B,)) for the unknowns ``z`` of the trials ``rows``."""
        x, _ = self.split(z)
        states, params = self.physical(z)
        misfit = (x - self.y[rows]) / self.noise_std * self.observed[rows]
        scale = torch.as_tensor(self.normalisation.state_scale, dtype=z.dtype)
        residual = one_step_residual(states, params, self.system, self.dt) / (scale * self.model_error_std)
        prior = (params - self.prior_mean) / self.prior_std
        return {
            "observation": 0.5 * misfit.pow(2).sum(dim=(1, 2)),
            "model": 0.5 * residual.pow(2).sum(dim=(1, 2)),
            "prior": 0.5 * prior.pow(2).sum(dim=1),
        }

    def __call__(self, z: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
        """J (B,) of the trials ``rows``."""
        return sum(self.terms(z, rows).values())

    def value_and_grad(self, z: torch.Tensor, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """J and its gradient (each row its own trial's) by autograd through the DP5 step."""
        with torch.enable_grad():
            z = z.detach().requires_grad_(True)
            f = self(z, rows)
            (g,) = torch.autograd.grad(f.sum(), z)
        if self.freeze_params:
            g[:, self.shape[0] * self.shape[1] :] = 0.0
        return f.detach(), g

    def pack(self, states_norm: torch.Tensor, params_norm: torch.Tensor) -> torch.Tensor:
        """``z`` from normalised states (B, L, D) and parameters (B, P)."""
        return torch.cat([states_norm.flatten(1), params_norm], dim=1)

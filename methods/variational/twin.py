"""Cycled strong-constraint 4D-Var on a published twin experiment, to calibrate the
variational machinery: DAPPER's Lorenz-96 setup of Bocquet and Sakov (2013, fig. 4; 40
variables, RK4 at dt 0.05, every variable observed every 0.2 with R = I), where DAPPER's
``Var4D`` scores rmse.a 0.46, 0.39 and 0.37 with lags 1, 2 and 4 (background scalings xB
0.2, 0.1 and 0.02; ``dapper/mods/Lorenz96/sakov2008.py``).

The scheme, as DAPPER's ``Var4D`` runs it (``dapper/da_methods/variational.py``):

* the background covariance is static: ``B = xB I``. The published scores were made with
  DAPPER's original ``Var4D``, whose ``B=None`` default was the identity (``B = eye(Nx)``,
  commit 66b03d42, 2019-06-21, where the scores already stand); since 07386226 (2019-10-02)
  the default is the truth's climatological covariance ``np.cov(xx.T)``, about 13 I on
  Lorenz-96, so the published xB no longer match it (that B scores 0.664 / 0.591 / 0.491);
* the window holds the last ``lag`` observation cycles and moves by one cycle; only the
  newest observation (at the window's end) is assimilated, each one once;
* each analysis is incremental: ``x0 = xb + B^(1/2) w`` at the window's start, and 10
  Gauss-Newton iterations ``(I + Y'Y) dw = Y'dy - w`` with ``Y`` the observed tangent
  linear model of the window applied to ``B^(1/2)`` and ``dy`` the scaled innovation at
  the window's end. DAPPER's tangent model is the exponential of each step's frozen
  Jacobian; here it is the RK4 window's own Jacobian, by central differences in one
  batched forecast (DAPPER's ``FD_Jac`` alternative), which needs no differentiable model;
* the analysis at the observation time is the last iterate's forecast plus its linearised
  increment; the smoothed window start, propagated one cycle, is the next background
  (until the window is full it stays at t = 0).

The score is DAPPER's rmse.a: after burn-in, the time mean of the spatial RMS error at the
analysis times, here also averaged over seeds. The truth and observations come from
``methods.ensemble.twin`` (shared with the ensemble twins).

Measured at DAPPER's length (1000 cycles, T = 200; seeds 0 and 1; 10 iterations): lag 1
0.457, lag 2 0.400, lag 4 0.385 (seeds 2 and 3: 0.375), against the published 0.46, 0.39
and 0.37; quick (250 cycles, seed 0): 0.472, 0.410, 0.393.
"""

from __future__ import annotations

import numpy as np

from pidm_bench.methods.ensemble.twin import TwinSetup, simulate_twin, spatial_rms
from pidm_bench.science.integrators import rk4_integrate

GAUSS_NEWTON_ITERATIONS = 10  # DAPPER's Var4D default (nIter; wtol 0 never stops early)
# central-difference step of the tangent linear model: its truncation error (h^2 times the
# third derivative, ~1e-10 on Lorenz-96's states of order 10) is far below the increments
JACOBIAN_STEP = 1e-5


def _background_sqrt(n_trials: int, dim: int, xb: float) -> np.ndarray:
    """(S, n, n) symmetric square roots of B = ``xb`` I (the published runs' B)."""
    return np.broadcast_to(np.sqrt(xb) * np.eye(dim), (n_trials, dim, dim))


def var4d_twin(
    setup: TwinSetup, lag: int, xb: float, seeds: list[int], iterations: int = GAUSS_NEWTON_ITERATIONS
) -> float:
    """rmse.a of cycled strong-constraint 4D-Var with a window of ``lag`` cycles on
    ``setup``, the mean over ``seeds``, all seeds as one batch."""
    twin = simulate_twin(setup, 0, seeds)
    truth, y = twin.truth, twin.y
    params = np.asarray(setup.params, dtype=float)
    n_trials, n_steps, dim = truth.shape
    b12 = _background_sqrt(n_trials, dim, xb)
    r_inv_sqrt = 1.0 / np.sqrt(setup.obs_var)
    eye = np.eye(dim)
    offsets = np.concatenate([np.zeros((1, dim)), JACOBIAN_STEP * eye, -JACOBIAN_STEP * eye])

    def forecast(x: np.ndarray, cycles: int) -> np.ndarray:
        for _ in range(cycles):
            x = rk4_integrate(setup.field, x, params, setup.step, setup.substeps)
        return x

    def linearised(x0: np.ndarray, cycles: int) -> tuple[np.ndarray, np.ndarray]:
        """The forecast (S, n) and its Jacobian (S, n, n) by central differences, one
        batched forecast of the 2n + 1 perturbed states."""
        out = forecast(x0[:, None, :] + offsets, cycles)
        jacobian = (out[:, 1 : dim + 1] - out[:, dim + 1 :]) / (2 * JACOBIAN_STEP)
        return out[:, 0], jacobian.transpose(0, 2, 1)

    analyses = np.full((n_trials, n_steps, dim), np.nan)
    background = np.tile(np.asarray(setup.x0_mean, dtype=float), (n_trials, 1))
    for ko in range(1, n_steps):  # the observation at stored step ko ends the window
        cycles = ko - max(0, ko - lag)
        w = np.zeros((n_trials, dim))
        for _ in range(iterations):
            x_end, jacobian = linearised(background + (b12 @ w[..., None])[..., 0], cycles)
            tangent = r_inv_sqrt * jacobian @ b12  # (S, n, n): observed TLM of B^(1/2)
            innovation = r_inv_sqrt * (y[:, ko] - x_end)
            gradient = (tangent.transpose(0, 2, 1) @ innovation[..., None])[..., 0] - w
            dw = np.linalg.solve(eye + tangent.transpose(0, 2, 1) @ tangent, gradient[..., None])[..., 0]
            w = w + dw
        analyses[:, ko] = x_end + ((tangent / r_inv_sqrt) @ dw[..., None])[..., 0]
        smoothed = background + (b12 @ w[..., None])[..., 0]
        # the window is full once it spans ``lag`` cycles: from then on it moves one cycle
        background = forecast(smoothed, 1) if cycles == lag else smoothed
    errors = spatial_rms(analyses, truth)[:, setup.burn_in :]
    observed = twin.mask[:, setup.burn_in :]
    return float(np.mean([row[m].mean() for row, m in zip(errors, observed, strict=True)]))

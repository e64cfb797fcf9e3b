"""Scoring one trial's reconstruction against the frozen ground truth (the harness side:
methods never import this)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pidm_bench import metrics
from pidm_bench.lyapunov import max_lyapunov
from pidm_bench.systems import System


class OutputError(ValueError):
    """A method returned something that does not fit the interface (shape, type)."""


def check_output(
    states: Any, params: Any, system: System, n_trials: int, length: int, estimates_parameters: bool
) -> None:
    """Raise a one-line OutputError when a method's output has the wrong shape."""
    expected = (n_trials, length, system.state_dim)
    shape = getattr(states, "shape", None)
    if shape is None or tuple(shape) != expected:
        raise OutputError(f"states have shape {shape}, expected {expected} (trials, steps, state channels)")
    if estimates_parameters:
        pshape = getattr(params, "shape", None)
        if pshape is None or tuple(pshape) != (n_trials, system.param_dim):
            raise OutputError(f"params have shape {pshape}, expected {(n_trials, system.param_dim)}")


def score_trial(
    system: System,
    x_hat: np.ndarray,
    x: np.ndarray,
    mask: np.ndarray,
    dt: float,
    p_hat: np.ndarray | None,
    p: np.ndarray,
    scale: np.ndarray,
    mle_truth: float,
) -> tuple[str, dict[str, Any]]:
    """Status ('ok' or 'diverged') and every metric of one trial."""
    x_hat = np.asarray(x_hat, dtype=float)
    diverged = metrics.is_diverged(x_hat, system.amplitude_bound)
    with np.errstate(all="ignore"):
        raw = metrics.rmse(x_hat, x)
        out: dict[str, Any] = {
            "rmse": raw,
            "rmse_paper": metrics.paper_score(raw),
            "nrmse": metrics.normalised_rmse(x_hat, x, scale),
            "rmse_unobserved": metrics.rmse(x_hat, x, where=~mask),
            "spatial_rms": metrics.mean_spatial_rms(x_hat, x),
            "mle_truth": mle_truth,
            "mle_reconstruction": float("nan") if diverged else max_lyapunov(x_hat, dt, system.lyapunov),
        }
    midpoint = system.midpoint_params()
    out["mape_midpoint"] = dict(zip(system.param_names, metrics.mape(midpoint, p).tolist(), strict=True))
    if p_hat is not None:
        p_hat = np.asarray(p_hat, dtype=float)
        out["mape"] = dict(zip(system.param_names, metrics.mape(p_hat, p).tolist(), strict=True))
        out["param_estimates"] = dict(zip(system.param_names, p_hat.tolist(), strict=True))
    return ("diverged" if diverged else "ok"), out

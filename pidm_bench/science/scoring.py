"""Scoring one trial's reconstruction against the frozen ground truth (the harness side:
methods never import this)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pidm_bench.core.kinds import DIVERGED, OK, Status
from pidm_bench.science import metrics
from pidm_bench.science.lyapunov import max_lyapunov
from pidm_bench.systems import System


class OutputError(ValueError):
    """A method returned something that does not fit the interface (shape, type)."""


def _float_array(name: str, value: Any, expected: tuple[int, ...], layout: str) -> None:
    """Raise a one-line OutputError unless ``value`` is a real floating array of ``expected``
    shape (a str, bool, integer or complex array is refused, not cast: casting would drop
    an imaginary part or score text)."""
    shape = getattr(value, "shape", None)
    if shape is None or tuple(shape) != expected:
        raise OutputError(f"{name} have shape {shape}, expected {expected} ({layout})")
    dtype = np.asarray(value).dtype
    if dtype.kind != "f":
        raise OutputError(f"{name} have dtype {dtype}, expected a real floating dtype (float32 or float64)")


def check_output(
    states: Any,
    params: Any,
    system: System,
    n_trials: int,
    length: int,
    estimates_parameters: bool,
    samples: Any = None,
) -> None:
    """Raise a one-line OutputError when a method's output has the wrong shape or dtype."""
    _float_array("states", states, (n_trials, length, system.state_dim), "trials, steps, state channels")
    if estimates_parameters:
        _float_array("params", params, (n_trials, system.param_dim), "trials, parameters")
    if samples is not None:
        shape = getattr(samples, "shape", ())
        n_samples = shape[1] if len(shape) == 4 else -1
        expected = (n_trials, n_samples, length, system.state_dim)
        _float_array("samples", samples, expected, "trials, samples, steps, channels")


def score_trial(
    *,
    system: System,
    x_hat: np.ndarray,
    x: np.ndarray,
    mask: np.ndarray,
    dt: float,
    p_hat: np.ndarray | None,
    p: np.ndarray,
    scale: np.ndarray,
    mle_truth: float,
    channels: np.ndarray | None = None,
) -> tuple[Status, dict[str, Any]]:
    """Status (OK or DIVERGED) and every metric of one trial: the reconstruction ``x_hat``
    against the true states ``x`` (observed where ``mask``), sampled ``dt`` apart, the
    estimated parameters ``p_hat`` (None: the method estimates none) against the true ``p``,
    ``scale`` the normalisation's state scale and ``mle_truth`` the truth's MLE
    (``pidm_bench.science.truth``); with ``channels`` (a partial-observation protocol) also
    the RMSE of the observed and the unobserved channels apart. Keyword-only: a swapped
    pair of arrays would score silently."""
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
        if channels is not None:
            out["rmse_observed_channels"] = metrics.rmse(x_hat[:, channels], x[:, channels])
            out["rmse_unobserved_channels"] = metrics.rmse(x_hat[:, ~channels], x[:, ~channels])
    midpoint = system.midpoint_params()
    out["mape_midpoint"] = dict(zip(system.param_names, metrics.mape(midpoint, p).tolist(), strict=True))
    if p_hat is not None:
        p_hat = np.asarray(p_hat, dtype=float)
        out["mape"] = dict(zip(system.param_names, metrics.mape(p_hat, p).tolist(), strict=True))
        out["param_estimates"] = dict(zip(system.param_names, p_hat.tolist(), strict=True))
    return (DIVERGED if diverged else OK), out

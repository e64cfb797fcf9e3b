"""Per-trial scores (paper section 6): RMSE in physical units and its variants, the
divergence flag with the paper's scoring rule, and parameter MAPE."""

from __future__ import annotations

import numpy as np

PAPER_NAN_SCORE = 999.0
PAPER_CLIP = 1e6


def rmse(x_hat: np.ndarray, x: np.ndarray, where: np.ndarray | None = None) -> float:
    """Root mean square error over all L x D entries (paper eq. rmse), or over the time
    indices selected by the boolean ``where`` (L,)."""
    err = (np.asarray(x_hat, dtype=float) - x) ** 2
    if where is not None:
        err = err[where]
    return float(np.sqrt(np.mean(err)))


def normalised_rmse(x_hat: np.ndarray, x: np.ndarray, scale: np.ndarray) -> float:
    """RMSE after dividing each channel by ``scale`` (half its training range), so channels
    and systems of different magnitudes are comparable."""
    return rmse(np.asarray(x_hat) / scale, np.asarray(x) / scale)


def mean_spatial_rms(x_hat: np.ndarray, x: np.ndarray) -> float:
    """Time mean of the per-step spatial RMS error (the data-assimilation convention)."""
    return float(np.mean(np.sqrt(np.mean((np.asarray(x_hat, dtype=float) - x) ** 2, axis=-1))))


def is_diverged(x_hat: np.ndarray, amplitude_bound: float) -> bool:
    """Non-finite anywhere, or beyond ten times the system's amplitude bound."""
    x_hat = np.asarray(x_hat, dtype=float)
    return bool(not np.all(np.isfinite(x_hat)) or np.max(np.abs(x_hat)) > 10 * amplitude_bound)


def paper_score(value: float) -> float:
    """The paper's rule for aggregating RMSE: NaN/Inf -> 999, clipped to +-1e6."""
    if not np.isfinite(value):
        return PAPER_NAN_SCORE
    return float(np.clip(value, -PAPER_CLIP, PAPER_CLIP))


def mape(p_hat: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Absolute percentage error per parameter, ``|p_hat - p| / |p| * 100``."""
    return np.abs(np.asarray(p_hat, dtype=float) - p) / np.abs(p) * 100.0

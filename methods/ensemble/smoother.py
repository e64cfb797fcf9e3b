"""The ensemble Rauch-Tung-Striebel smoother (Rauch, Tung and Striebel 1965, in the
ensemble form of Raanes 2016, "On the ensemble Rauch-Tung-Striebel smoother and its
equivalence to the ensemble Kalman smoother", QJRMS).

The backward gain of step k is J_k = C(x^a_k, x^f_{k+1}) C(x^f_{k+1})^+, from the analysis
ensemble at k and the forecast ensemble it produced at k+1, and the smoothed mean is
x^s_k = x^a_k + J_k (x^s_{k+1} - x^f_{k+1}), starting from x^s_{L-1} = x^a_{L-1}. The
gains are computed during the forward pass, so the means need no ensemble history.

The smoothed members (the smoother's samples) follow the same recursion member by member,
x^s_{k,i} = x^a_{k,i} + J_k (x^s_{k+1,i} - x^f_{k+1,i}) (Raanes 2016, eq. 7): that needs
the analysis and forecast members of every step, which the filter keeps on request. Their
mean is the smoothed mean up to rounding; the reconstruction stays the mean recursion's.
"""

from __future__ import annotations

import numpy as np

# Eigenvalues of C(x^f) below this share of the largest are dropped by the pseudo-inverse
# (a collapsed ensemble direction carries no information to pass backwards).
_PINV_RCOND = 1e-10


def rts_gain(analysis: np.ndarray, forecast: np.ndarray) -> np.ndarray:
    """Backward gains J (b, n, n) from ``analysis`` (b, N, n), the ensemble at step k, and
    ``forecast`` (b, N, n), the same members propagated to step k+1."""
    a = analysis - analysis.mean(axis=1, keepdims=True)
    f = forecast - forecast.mean(axis=1, keepdims=True)
    cross = np.einsum("bin,bik->bnk", a, f)
    forecast_cov = np.einsum("bin,bik->bnk", f, f)
    # The 1/(N-1) factors cancel.
    return cross @ np.linalg.pinv(forecast_cov, rcond=_PINV_RCOND, hermitian=True)


def rts_smooth(mean_a: np.ndarray, mean_f: np.ndarray, gains: np.ndarray, damping: float = 1.0) -> np.ndarray:
    """Smoothed means (B, L, n) from filter analysis means ``mean_a`` (B, L, n), forecast
    means ``mean_f`` (B, L, n) and gains ``gains`` (B, L-1, n, n) (gains[:, k] links step
    k to k+1). ``damping`` < 1 multiplies every gain (the decorrelation factor DAPPER
    uses to keep sampling noise in J from accumulating over long backward passes)."""
    smoothed = np.empty_like(mean_a)
    smoothed[:, -1] = mean_a[:, -1]
    for k in range(mean_a.shape[1] - 2, -1, -1):
        correction = smoothed[:, k + 1] - mean_f[:, k + 1]
        smoothed[:, k] = mean_a[:, k] + damping * np.einsum("bij,bj->bi", gains[:, k], correction)
    return smoothed


def rts_smooth_members(
    members_a: np.ndarray, members_f: np.ndarray, gains: np.ndarray, damping: float = 1.0
) -> np.ndarray:
    """Smoothed members (B, N, L, n), in the dtype of ``members_a``, from the filter's
    analysis and forecast members ``members_a``, ``members_f`` (B, N, L, n) and the gains
    of ``rts_smooth``, with the same ``damping``; each step's update in float64."""
    smoothed = np.empty_like(members_a)
    smoothed[:, :, -1] = members_a[:, :, -1]
    following = members_a[:, :, -1].astype(float)
    for k in range(members_a.shape[2] - 2, -1, -1):
        correction = following - members_f[:, :, k + 1]
        following = members_a[:, :, k] + damping * np.einsum("bij,bmj->bmi", gains[:, k], correction)
        smoothed[:, :, k] = following
    return smoothed

"""The maximal Lyapunov exponent by the Rosenstein et al. (1993) method.

Applied to one trajectory's samples (the reconstruction itself, or the ground truth),
with the paper's per-system settings (Appendix B): delay embedding of dimension ``m``
and lag ``tau`` of the highest-variance channel, each embedded point's nearest neighbour
outside a temporal exclusion window of ``min_tsep`` steps, the mean log distance of
neighbour pairs followed for ``tlen`` steps, and the least-squares slope of that curve
against time, fitted over every tracked step k = 0 .. tlen - 1 (k dt from 0 to
(tlen - 1) dt: the whole curve, its early rise and its saturation alike, as the paper's
code fits it). At the benchmark's L = 1000 the estimate is biased low (the paper's
finite-sample Lorenz value is 0.573 against the asymptotic 0.906); on long trajectories
it recovers the exponent.

The paper's text averages the estimate over three non-overlapping windows of the
trajectory (``windows=3``); at L = 1000 a window is 333 samples, too few for the Rossler
and Rabinovich-Fabrikant settings (min_tsep + tlen of 600 and 200 samples), so the
benchmark's own figures use the whole trajectory (``windows=1``).
"""

from __future__ import annotations

import warnings

import numpy as np

from pidm_bench.systems.base import LyapunovSettings


def delay_embed(series: np.ndarray, m: int, tau: int) -> np.ndarray:
    """Delay vectors ``(s_i, s_{i+tau}, ..., s_{i+(m-1)tau})``, shape (n - (m-1)tau, m)."""
    n = len(series) - (m - 1) * tau
    if n <= 0:
        raise ValueError(f"series of length {len(series)} too short for m={m}, tau={tau}")
    return np.stack([series[k * tau : k * tau + n] for k in range(m)], axis=1)


def nearest_neighbours(points: np.ndarray, min_tsep: int, usable: int, chunk: int = 2048) -> np.ndarray:
    """For each of the first ``usable`` points, the index of its nearest neighbour among the
    first ``usable`` points more than ``min_tsep`` steps away in time (-1 if none)."""
    candidates = points[:usable]
    idx = np.arange(usable)
    out = np.full(usable, -1)
    sq = np.sum(candidates**2, axis=1)
    for start in range(0, usable, chunk):
        rows = slice(start, min(usable, start + chunk))
        d2 = sq[rows, None] + sq[None, :] - 2.0 * candidates[rows] @ candidates.T
        d2[np.abs(idx[rows, None] - idx[None, :]) <= min_tsep] = np.inf
        best = np.argmin(d2, axis=1)
        found = np.isfinite(d2[np.arange(len(best)), best])
        out[rows] = np.where(found, best, -1)
    return out


def divergence_curve(series: np.ndarray, settings: LyapunovSettings) -> np.ndarray:
    """Mean log distance of nearest-neighbour pairs after k = 0 .. tlen-1 steps (NaN where
    no pair has a positive distance)."""
    points = delay_embed(np.asarray(series, dtype=float), settings.m, settings.tau)
    usable = len(points) - settings.tlen + 1
    if usable <= settings.min_tsep + 1:
        raise ValueError(
            f"{len(series)} samples too few for min_tsep={settings.min_tsep}, tlen={settings.tlen}"
        )
    neighbour = nearest_neighbours(points, settings.min_tsep, usable)
    i = np.nonzero(neighbour >= 0)[0]
    j = neighbour[i]
    curve = np.full(settings.tlen, np.nan)
    for k in range(settings.tlen):
        d = np.linalg.norm(points[i + k] - points[j + k], axis=1)
        d = d[d > 0]
        if len(d):
            curve[k] = np.mean(np.log(d))
    return curve


class LyapunovSpacingWarning(UserWarning):
    """The estimator was handed a sample spacing other than the one its settings count in."""


def max_lyapunov(states: np.ndarray, dt: float, settings: LyapunovSettings, windows: int = 1) -> float:
    """Rosenstein MLE of a trajectory ``states`` (L, D) sampled every ``dt``.

    Uses the highest-variance channel (as the paper's code does). Returns NaN for a
    trajectory whose samples are constant or non-finite, where no exponent is defined.
    ``windows`` > 1 is the mean of the estimates on that many non-overlapping windows (the
    paper's text); a window too short for the settings is a ValueError. A ``dt`` other
    than ``settings.dt`` warns: the settings' lags and lengths are counted in samples of
    that spacing, so another spacing changes what they mean.
    """
    if abs(dt - settings.dt) > 1e-9 * settings.dt:
        warnings.warn(
            f"max_lyapunov got dt = {dt:g} but its settings count steps of {settings.dt:g}; "
            "the embedding lag and fit length change meaning",
            LyapunovSpacingWarning,
            stacklevel=2,
        )
    states = np.asarray(states, dtype=float)
    if windows > 1:
        size = len(states) // windows
        estimates = [_mle(states[w * size : (w + 1) * size], dt, settings) for w in range(windows)]
        finite = [e for e in estimates if np.isfinite(e)]
        return float(np.mean(finite)) if finite else float("nan")
    return _mle(states, dt, settings)


def _mle(states: np.ndarray, dt: float, settings: LyapunovSettings) -> float:
    if not np.all(np.isfinite(states)):
        return float("nan")
    channel = states[:, int(np.argmax(states.var(axis=0)))]
    if np.ptp(channel) == 0:
        return float("nan")
    curve = divergence_curve(channel, settings)
    ok = np.isfinite(curve)
    if ok.sum() < 2:
        return float("nan")
    k = np.arange(settings.tlen)[ok]
    slope = np.polyfit(k * dt, curve[ok], 1)[0]
    return float(slope)

"""Probabilistic scores of one trial's samples (an ensemble's members, a generative
method's draws) against the true trajectory: the fair CRPS, the spread-skill ratio, the
coverage of central intervals and the rank histogram.

Every score is over the same entries as the headline RMSE (``metrics.rmse``): all L x D
entries, in physical units, no burn-in; the CRPS also over the unobserved time steps, as
``rmse_unobserved``. Samples are ``(S, L, D)``, the truth ``(L, D)``.

* CRPS, the fair (unbiased) ensemble estimator (Ferro 2014; Zamo and Naveau 2018),
  ``mean_i |x_i - y| - sum_{i,j} |x_i - x_j| / (2 S (S - 1))``: its expectation over
  ensembles of S exchangeable draws is the CRPS of the distribution they are drawn from, at
  any S (the plain estimator, ``/ (2 S^2)``, favours small ensembles). The pair sum is
  ``2 sum_i (2 i - S - 1) x_(i)`` over the sorted members, O(S log S) per entry and no
  S x S array. One member has no spread term: its CRPS is its absolute error, which is
  also how a point estimate is scored (CRPS of a point mass = MAE).
* Spread-skill: ``sqrt((S + 1) / S) * spread / skill``, spread the root mean over entries
  of the members' variance (ddof 1), skill the RMSE of the members' mean (not the method's
  point estimate, which may be a median). For S exchangeable draws of the truth's own
  distribution E[(mean - y)^2] = (1 + 1/S) E[var], so the factor makes a calibrated
  ensemble score 1 at any S; below 1 under-dispersed, above 1 over-dispersed.
* Coverage: the share of entries whose truth lies in the central 50% (90%) interval of the
  members, between the empirical quantiles of Weibull plotting positions p (S + 1)
  (``np.quantile(method="weibull")``): the interval between order statistics i < j holds
  an exchangeable truth with probability (j - i) / (S + 1), so the coverage is nominal
  once the positions fall inside 1..S (S >= 19 for 90%, S >= 3 for 50%); with fewer members
  the interval is clipped to the range and covers less than nominal.
* Rank histogram: counts over the S + 1 ranks of the truth among the members (how many
  members lie below it), one count per entry: flat for exchangeable draws, U-shaped for an
  under-dispersed ensemble, dome-shaped for an over-dispersed one.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pidm_bench.science.metrics import rmse

# what ``crps_kind`` says in a record: scored from the method's samples, or from its point
# estimate (CRPS = MAE, no spread, coverage or ranks)
ENSEMBLE = "ensemble"
POINT = "point"
CENTRAL_INTERVALS = (0.5, 0.9)


def coverage_key(level: float) -> str:
    """The metric a central ``level`` interval's coverage is recorded under (``coverage_50``)."""
    return f"coverage_{round(100 * level)}"


def nominal_from(level: float) -> int:
    """The fewest members whose central ``level`` interval can reach its nominal coverage:
    the Weibull positions p (S + 1) must lie within 1..S, p = (1 - level) / 2 (3 for 50%,
    19 for 90%)."""
    return math.ceil(2.0 / (1.0 - level) - 1e-9) - 1


def crps_entries(samples: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The fair CRPS of every entry of ``x`` (...) under the members ``samples`` (S, ...)."""
    members = np.sort(np.asarray(samples, dtype=float), axis=0)
    n = members.shape[0]
    skill = np.mean(np.abs(members - x), axis=0)
    if n == 1:
        return skill
    weights = (2.0 * np.arange(1, n + 1) - n - 1).reshape((n,) + (1,) * (members.ndim - 1))
    pair_sum = 2.0 * np.sum(weights * members, axis=0)  # sum over i, j of |x_i - x_j|
    return skill - pair_sum / (2.0 * n * (n - 1))


def spread_skill(samples: np.ndarray, x: np.ndarray) -> tuple[float, float, float]:
    """``(ratio, spread, skill)``: the corrected spread-skill ratio of the members
    ``samples`` (S, L, D) against ``x`` (L, D), the root mean ensemble variance (ddof 1)
    and the RMSE of the ensemble mean. One member has no spread: NaN ratio and spread."""
    members = np.asarray(samples, dtype=float)
    n = members.shape[0]
    skill = rmse(members.mean(axis=0), x)
    if n == 1:
        return float("nan"), float("nan"), skill
    spread = float(np.sqrt(np.mean(members.var(axis=0, ddof=1))))
    return float(np.sqrt((n + 1) / n) * spread / skill), spread, skill


def coverage(samples: np.ndarray, x: np.ndarray, level: float) -> float:
    """The share of entries of ``x`` inside the members' central ``level`` interval."""
    low, high = np.quantile(
        np.asarray(samples, dtype=float), [(1 - level) / 2, (1 + level) / 2], axis=0, method="weibull"
    )
    return float(np.mean((x >= low) & (x <= high)))


def rank_histogram(samples: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Counts (S + 1,) of the truth's rank among the members over every entry of ``x``:
    bin r counts the entries with exactly r members below the truth."""
    members = np.asarray(samples, dtype=float)
    ranks = np.sum(members < np.asarray(x, dtype=float), axis=0)
    return np.bincount(ranks.ravel(), minlength=members.shape[0] + 1)


def ensemble_scores(samples: np.ndarray, x: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
    """The probabilistic metrics of one trial's record: ``samples`` (S, L, D) against the
    truth ``x`` (L, D), observed at the time steps ``mask`` (L,). Non-finite samples (a
    diverged trial) give NaN scores (999 in the tables) and no rank histogram."""
    members = np.asarray(samples, dtype=float)
    crps = crps_entries(members, x)
    out: dict[str, Any] = {
        "crps_kind": ENSEMBLE,
        "crps_members": int(members.shape[0]),
        "crps": float(np.mean(crps)),
        "crps_unobserved": float(np.mean(crps[~mask])),
    }
    coverages = [coverage_key(level) for level in CENTRAL_INTERVALS]
    if not np.isfinite(members).all():  # a lost ensemble: NaN scores, no ranks to count
        spreads = ("spread_skill", "ensemble_spread", "ensemble_mean_rmse")
        return {**out, **dict.fromkeys((*spreads, *coverages), float("nan")), "rank_histogram": None}
    ratio, spread, skill = spread_skill(members, x)
    return {
        **out,
        "spread_skill": ratio,
        "ensemble_spread": spread,
        "ensemble_mean_rmse": skill,
        **{key: coverage(members, x, level) for key, level in zip(coverages, CENTRAL_INTERVALS, strict=True)},
        "rank_histogram": rank_histogram(members, x).tolist(),
    }


def point_scores(x_hat: np.ndarray, x: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
    """The same metrics for a point estimate ``x_hat`` (L, D): CRPS = MAE (a point mass),
    and no spread, coverage or ranks (None)."""
    error = np.abs(np.asarray(x_hat, dtype=float) - x)
    return {
        "crps_kind": POINT,
        "crps_members": None,
        "crps": float(np.mean(error)),
        "crps_unobserved": float(np.mean(error[~mask])),
        "spread_skill": None,
        "ensemble_spread": None,
        "ensemble_mean_rmse": None,
        **dict.fromkeys(map(coverage_key, CENTRAL_INTERVALS)),
        "rank_histogram": None,
    }

"""Per-condition statistics (paper section 6): summaries, bootstrap intervals, the paired
two-sided Wilcoxon signed-rank test and Holm's correction, all through scipy."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Summary:
    """Mean, std (ddof 1), median, interquartile range and a bootstrap 95% CI of the mean."""

    n: int
    mean: float
    std: float
    median: float
    iqr: float
    ci_low: float
    ci_high: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def summarise(values: np.ndarray, confidence: float = 0.95, resamples: int = 9999, seed: int = 0) -> Summary:
    """Summary of finite ``values``; the CI is scipy's BCa bootstrap of the mean (percentile
    when BCa is undefined, e.g. for constant values)."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        nan = float("nan")
        return Summary(0, nan, nan, nan, nan, nan, nan)
    std = float(np.std(x, ddof=1)) if n > 1 else float("nan")
    low = high = float(np.mean(x))
    if n > 1 and np.ptp(x) > 0:
        low, high = _bootstrap_ci(x, confidence, resamples, seed, "BCa")
        if not (np.isfinite(low) and np.isfinite(high)):  # BCa undefined: fall back
            low, high = _bootstrap_ci(x, confidence, resamples, seed, "percentile")
    return Summary(n, float(np.mean(x)), std, float(np.median(x)), float(stats.iqr(x)), low, high)


def _bootstrap_ci(
    x: np.ndarray, confidence: float, resamples: int, seed: int, method: str
) -> tuple[float, float]:
    ci = stats.bootstrap(
        (x,),
        np.mean,
        confidence_level=confidence,
        n_resamples=resamples,
        method=method,
        random_state=np.random.default_rng(seed),
    ).confidence_interval
    return float(ci.low), float(ci.high)


def wilcoxon_paired(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided paired Wilcoxon signed-rank p-value of ``a`` against ``b`` (scipy defaults,
    as the paper); NaN when fewer than two pairs differ."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    keep = np.isfinite(a) & np.isfinite(b)
    if np.count_nonzero(a[keep] != b[keep]) < 2:
        return float("nan")
    return float(stats.wilcoxon(a[keep], b[keep], alternative="two-sided").pvalue)


def welch_from_summary(mean_a: float, std_a: float, n_a: int, mean_b: float, std_b: float, n_b: int) -> float:
    """Two-sided Welch t-test p-value from two samples' means, stds (ddof 1) and sizes: how
    a published mean +- std is compared with ours when only the summary was published."""
    if min(n_a, n_b) < 2 or not np.all(np.isfinite([mean_a, std_a, mean_b, std_b])):
        return float("nan")
    return float(stats.ttest_ind_from_stats(mean_a, std_a, n_a, mean_b, std_b, n_b, equal_var=False).pvalue)


def holm(p_values: list[float]) -> list[float]:
    """Holm-Bonferroni step-down adjusted p-values: the k-th smallest of m is multiplied by
    m - k + 1, made monotone, capped at 1 (scipy has no Holm; NaNs pass through uncounted)."""
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full(len(p), np.nan)
    ok = np.nonzero(np.isfinite(p))[0]
    order = ok[np.argsort(p[ok])]
    m = len(order)
    scaled = (m - np.arange(m)) * p[order]
    adjusted[order] = np.minimum(1.0, np.maximum.accumulate(scaled))
    return adjusted.tolist()


def significance_label(p: float) -> str:
    """The paper's way of printing a p-value."""
    if not np.isfinite(p):
        return "n/a"
    if p < 0.001:
        return "p<0.001"
    if p < 0.05:
        return f"p={p:.3f}"
    return "n.s."

"""Per-condition statistics (paper section 6): summaries, bootstrap intervals, the paired
two-sided Wilcoxon signed-rank test and Holm's correction, all through scipy."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

# The significance level of every test in the package: a difference is significant, an
# equivalence (TOST) shown, a p-value printed as significant when p < ALPHA.
ALPHA = 0.05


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
    if p < ALPHA:
        return f"p={p:.3f}"
    return "n.s."


def ddof1_std(std_ddof0: float, n: int) -> float:
    """A published population std (ddof 0, the paper's main table) as the sample std
    (ddof 1) every test here expects: times sqrt(n / (n - 1))."""
    return float(std_ddof0 * np.sqrt(n / (n - 1)))


@dataclass(frozen=True)
class Equivalence:
    """Two one-sided Welch tests (TOST) of |ours - published| < ``margin`` x published, and
    the 95% CI of the ratio ours / published (log scale, delta method). ``equivalent`` is
    the claim "agrees within the margin" at level ALPHA; a non-significant difference is
    not equivalence."""

    ratio: float
    ratio_low: float
    ratio_high: float
    p_tost: float
    margin: float

    @property
    def equivalent(self) -> bool:
        return bool(np.isfinite(self.p_tost) and self.p_tost < ALPHA)


def equivalence_from_summary(
    mean_a: float, std_a: float, n_a: int, mean_b: float, std_b: float, n_b: int, margin: float = 0.25
) -> Equivalence:
    """TOST and ratio CI of sample A (ours) against B (a published mean, std ddof 1, n)."""
    nan = float("nan")
    values = np.array([mean_a, std_a, mean_b, std_b], dtype=float)
    if min(n_a, n_b) < 2 or not np.all(np.isfinite(values)) or mean_a <= 0 or mean_b <= 0:
        return Equivalence(nan, nan, nan, nan, margin)
    va, vb = std_a**2 / n_a, std_b**2 / n_b
    se = np.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va**2 / (n_a - 1) + vb**2 / (n_b - 1)) if se > 0 else np.inf
    delta = margin * mean_b
    diff = mean_a - mean_b
    if se == 0:
        p = 0.0 if abs(diff) < delta else 1.0
    else:
        p_low = stats.t.sf((diff + delta) / se, dof)  # H0: diff <= -delta
        p_high = stats.t.cdf((diff - delta) / se, dof)  # H0: diff >= +delta
        p = float(max(p_low, p_high))
    log_se = np.sqrt(va / mean_a**2 + vb / mean_b**2)
    ratio = mean_a / mean_b
    z = stats.norm.ppf(0.975)
    return Equivalence(
        float(ratio), float(ratio * np.exp(-z * log_se)), float(ratio * np.exp(z * log_se)), p, margin
    )


def _mean_ratio(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    """The statistic both ratio CIs bootstrap (vectorised over resamples)."""
    return np.mean(x, axis=axis) / np.mean(y, axis=axis)


def _ratio_ci(
    a: np.ndarray, b: np.ndarray, *, paired: bool, resamples: int, seed: int
) -> tuple[float, float]:
    """The 95% bootstrap CI of mean(a) / mean(b): BCa, percentile where BCa is undefined."""
    for method in ("BCa", "percentile"):
        ci = stats.bootstrap(
            (a, b),
            _mean_ratio,
            paired=paired,
            vectorized=True,
            n_resamples=resamples,
            method=method,
            random_state=np.random.default_rng(seed),
        ).confidence_interval
        if np.isfinite(ci.low) and np.isfinite(ci.high):
            return float(ci.low), float(ci.high)
    return float("nan"), float("nan")


def paired_ratio(
    a: np.ndarray, b: np.ndarray, resamples: int = 9999, seed: int = 0
) -> tuple[float, float, float]:
    """mean(a) / mean(b) over paired trials and its 95% bootstrap CI (trials resampled
    together; BCa, percentile where BCa is undefined): the effect size of "A's error is r
    times B's"."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    nan = float("nan")
    if len(a) < 2 or np.mean(b) <= 0:
        return nan, nan, nan

    point = float(np.mean(a) / np.mean(b))
    if np.ptp(a / np.where(b == 0, np.nan, b)) == 0:
        return point, point, point
    return (point, *_ratio_ci(a, b, paired=True, resamples=resamples, seed=seed))


def ratio_of_means(
    a: np.ndarray, b: np.ndarray, resamples: int = 9999, seed: int = 0
) -> tuple[float, float, float]:
    """mean(a) / mean(b) of two independent samples (different trials, unpaired) and its 95%
    bootstrap CI, each sample resampled on its own (BCa, percentile where BCa is undefined)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    nan = float("nan")
    if len(a) < 2 or len(b) < 2 or np.mean(b) <= 0:
        return nan, nan, nan
    point = float(np.mean(a) / np.mean(b))
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return point, point, point
    return (point, *_ratio_ci(a, b, paired=False, resamples=resamples, seed=seed))

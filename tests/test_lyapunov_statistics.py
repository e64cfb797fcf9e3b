"""The Rosenstein estimator recovers a known exponent; the statistics agree with scipy."""

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import solve_ivp

from pidm_bench.science.lyapunov import max_lyapunov
from pidm_bench.science.statistics import holm, summarise, welch_from_summary, wilcoxon_paired
from pidm_bench.systems import get_system


def _lorenz(params, n, x0=(1.0, 1.0, 20.0)):
    system = get_system("lorenz63")
    t = np.arange(n + 400) * 0.05
    sol = solve_ivp(
        lambda _, x: system.vector_field(x, np.asarray(params)),
        (0, t[-1]),
        x0,
        t_eval=t,
        method="DOP853",
        rtol=1e-9,
        atol=1e-9,
    )
    return system, sol.y.T[400:]


def test_rosenstein_recovers_the_lorenz_exponent_on_a_long_trajectory():
    system, x = _lorenz(get_system("lorenz63").canonical_params, 8000)
    mle = max_lyapunov(x, 0.05, system.lyapunov)
    assert mle == pytest.approx(0.906, rel=0.10)


def test_rosenstein_is_near_zero_or_below_on_a_fixed_point_trajectory():
    system, x = _lorenz((10.0, 15.0, 8.0 / 3.0), 1000, x0=(1.0, 2.0, 10.0))  # rho below the Hopf point
    assert max_lyapunov(x, 0.05, system.lyapunov) < 0.05


def test_rosenstein_of_a_limit_cycle_is_near_zero():
    t = np.arange(2000) * 0.05
    cycle = np.stack([np.sin(t), np.cos(t), np.sin(2 * t)], axis=1)
    assert abs(max_lyapunov(cycle, 0.05, get_system("lorenz63").lyapunov)) < 0.1


def test_three_window_mean_is_the_mean_of_the_window_estimates_and_too_short_windows_say_so():
    system, x = _lorenz(get_system("lorenz63").canonical_params, 3000)
    windows = [max_lyapunov(x[k * 1000 : (k + 1) * 1000], 0.05, system.lyapunov) for k in range(3)]
    assert max_lyapunov(x, 0.05, system.lyapunov, windows=3) == pytest.approx(np.mean(windows))
    rossler = get_system("rossler")  # min_tsep + tlen = 600 samples: a third of L = 1000 is too short
    with pytest.raises(ValueError, match="too few"):
        max_lyapunov(x[:1000], 0.05, rossler.lyapunov, windows=3)


def test_a_spacing_other_than_the_settings_warns():
    from pidm_bench.science.lyapunov import LyapunovSpacingWarning

    system, x = _lorenz(get_system("lorenz63").canonical_params, 1000)
    with pytest.warns(LyapunovSpacingWarning, match="dt = 0.0500294"):
        max_lyapunov(x, 0.0500294, system.lyapunov)  # the paper code's linspace spacing


def test_summary_agrees_with_numpy_and_scipy():
    x = np.random.default_rng(3).lognormal(size=30)
    s = summarise(np.append(x, np.nan))  # non-finite values are left out
    assert s.n == 30
    assert s.mean == pytest.approx(np.mean(x)) and s.std == pytest.approx(np.std(x, ddof=1))
    assert s.median == pytest.approx(np.median(x)) and s.iqr == pytest.approx(stats.iqr(x))
    ref = stats.bootstrap(
        (x,), np.mean, n_resamples=9999, method="BCa", random_state=np.random.default_rng(0)
    ).confidence_interval
    assert (s.ci_low, s.ci_high) == pytest.approx((ref.low, ref.high))
    assert s.ci_low < s.mean < s.ci_high


def test_wilcoxon_is_scipys_paired_two_sided_test():
    rng = np.random.default_rng(5)
    a = rng.normal(size=30)
    b = a + rng.normal(0.3, 0.5, size=30)
    assert wilcoxon_paired(a, b) == pytest.approx(stats.wilcoxon(a, b).pvalue)
    assert np.isnan(wilcoxon_paired(a, a))


def test_holm_step_down():
    # m = 4: sorted p 0.01, 0.02, 0.03, 0.04 -> 0.04, 0.06, 0.06, 0.06
    assert holm([0.03, 0.01, 0.04, 0.02]) == pytest.approx([0.06, 0.04, 0.06, 0.06])
    assert holm([0.5, 0.9])[1] == 1.0
    out = holm([0.01, float("nan")])
    assert out[0] == pytest.approx(0.01) and np.isnan(out[1])
    statsmodels = pytest.importorskip("statsmodels.stats.multitest")
    p = np.random.default_rng(1).uniform(0, 0.2, 12)
    np.testing.assert_allclose(holm(p.tolist()), statsmodels.multipletests(p, method="holm")[1])


def test_welch_from_summary_is_scipys_welch_test_on_the_samples():
    rng = np.random.default_rng(3)
    a, b = rng.normal(5.0, 2.0, 30), rng.normal(4.0, 3.0, 10)
    from_summary = welch_from_summary(a.mean(), a.std(ddof=1), len(a), b.mean(), b.std(ddof=1), len(b))
    assert from_summary == pytest.approx(stats.ttest_ind(a, b, equal_var=False).pvalue, rel=1e-12)
    assert np.isnan(welch_from_summary(1.0, 0.5, 1, 2.0, 0.5, 30))


def test_tost_and_the_ratio_ci_agree_with_statsmodels_and_the_delta_method():
    from statsmodels.stats.weightstats import ttost_ind

    from pidm_bench.science.statistics import ddof1_std, equivalence_from_summary, paired_ratio

    rng = np.random.default_rng(1)
    a, b = rng.normal(4.3, 1.0, 30), rng.normal(4.0, 1.4, 12)
    margin = 0.25 * b.mean()
    expected, _, _ = ttost_ind(a, b, -margin, margin, usevar="unequal")
    got = equivalence_from_summary(a.mean(), a.std(ddof=1), 30, b.mean(), b.std(ddof=1), 12, margin=0.25)
    assert got.p_tost == pytest.approx(expected, rel=1e-10)
    assert got.ratio_low < a.mean() / b.mean() < got.ratio_high
    # a large spread cannot show agreement even when the means coincide: not significant is not equal
    wide = equivalence_from_summary(4.0, 3.0, 10, 4.0, 3.0, 10, margin=0.1)
    assert not wide.equivalent and wide.ratio == pytest.approx(1.0)
    assert ddof1_std(np.std(a), 30) == pytest.approx(np.std(a, ddof=1))
    ratio, low, high = paired_ratio(2.0 * a, a)
    assert ratio == pytest.approx(2.0) and low == pytest.approx(2.0) and high == pytest.approx(2.0)
    noisy = a * rng.lognormal(0.0, 0.1, 30)
    r, lo, hi = paired_ratio(noisy, a)
    assert lo < r < hi and lo < 1.05 and hi > 0.95

"""The Rosenstein estimator recovers a known exponent; the statistics agree with scipy."""

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import solve_ivp

from pidm_bench.lyapunov import max_lyapunov
from pidm_bench.statistics import holm, summarise, welch_from_summary, wilcoxon_paired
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

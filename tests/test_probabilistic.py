"""The probabilistic scores (``pidm_bench.science.probabilistic``) against closed forms: the
Gaussian CRPS, the fair estimator's unbiasedness, CRPS = MAE for one member, nominal
coverage and a flat rank histogram for calibrated draws, a U for under-dispersed ones."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from pidm_bench.science import probabilistic as pb


def gaussian_crps(mu: float, sigma: float, y: np.ndarray) -> np.ndarray:
    """Gneiting and Raftery (2007): the CRPS of N(mu, sigma^2) at y."""
    z = (y - mu) / sigma
    return sigma * (z * (2 * stats.norm.cdf(z) - 1) + 2 * stats.norm.pdf(z) - 1 / np.sqrt(np.pi))


def test_large_gaussian_ensemble_matches_the_analytic_crps():
    rng = np.random.default_rng(0)
    y = np.array([-2.0, -0.3, 0.0, 1.1, 3.5])
    members = 1.5 + 2.0 * rng.standard_normal((20000, y.size))
    got = pb.crps_entries(members, y)
    np.testing.assert_allclose(got, gaussian_crps(1.5, 2.0, y), rtol=0.02)


def test_sorted_estimator_equals_the_pairwise_definition():
    rng = np.random.default_rng(1)
    members, y = rng.standard_normal((7, 4, 3)), rng.standard_normal((4, 3))
    pairs = np.abs(members[:, None] - members[None]).sum(axis=(0, 1))
    fair = np.abs(members - y).mean(axis=0) - pairs / (2 * 7 * 6)
    np.testing.assert_allclose(pb.crps_entries(members, y), fair, rtol=1e-12)


def test_fair_estimator_is_unbiased_where_the_plain_one_is_not():
    """The mean fair CRPS of many 3-member ensembles is the large-ensemble value; the plain
    estimator (pair sum / 2 S^2) is too high by E|X - X'| / (2 S)."""
    rng = np.random.default_rng(2)
    y = 0.7
    small = rng.standard_normal((3, 200000))
    fair = pb.crps_entries(small, np.full(small.shape[1], y)).mean()
    exact = float(gaussian_crps(0.0, 1.0, np.array(y)))
    assert fair == pytest.approx(exact, abs=0.005)
    pairs = np.abs(small[:, None] - small[None]).sum(axis=(0, 1))
    plain = (np.abs(small - y).mean(axis=0) - pairs / (2 * 3**2)).mean()
    assert plain - exact == pytest.approx((2 / np.sqrt(np.pi)) / (2 * 3), abs=0.005)


def test_one_member_is_its_absolute_error_and_a_point_estimate_is_its_mae():
    rng = np.random.default_rng(3)
    x_hat, x = rng.standard_normal((50, 3)), rng.standard_normal((50, 3))
    mask = np.zeros(50, dtype=bool)
    mask[::10] = True
    np.testing.assert_array_equal(pb.crps_entries(x_hat[None], x), np.abs(x_hat - x))
    point = pb.point_scores(x_hat, x, mask)
    assert point["crps_kind"] == pb.POINT
    assert point["crps"] == pytest.approx(np.abs(x_hat - x).mean())
    assert point["crps_unobserved"] == pytest.approx(np.abs(x_hat - x)[~mask].mean())
    assert point["coverage_90"] is None and point["spread_skill"] is None and point["rank_histogram"] is None


def _calibrated(rng: np.random.Generator, members: int, shape=(400, 5), scale: float = 1.0):
    """Truth and members drawn alike around a per-entry centre (the members' spread times
    ``scale``): exchangeable when scale = 1."""
    centre = rng.standard_normal(shape) * 3
    x = centre + rng.standard_normal(shape)
    samples = centre + scale * rng.standard_normal((members, *shape))
    return samples, x


def test_calibrated_ensemble_covers_the_nominal_share_and_scores_spread_skill_one():
    rng = np.random.default_rng(4)
    samples, x = _calibrated(rng, 40)
    assert pb.coverage(samples, x, 0.5) == pytest.approx(0.5, abs=0.03)
    assert pb.coverage(samples, x, 0.9) == pytest.approx(0.9, abs=0.02)
    ratio, spread, skill = pb.spread_skill(samples, x)
    assert ratio == pytest.approx(1.0, abs=0.03)
    # without the (S + 1) / S factor a small calibrated ensemble looks under-dispersed
    small, xs = _calibrated(rng, 3, shape=(4000, 5))
    ratio_small, spread_small, skill_small = pb.spread_skill(small, xs)
    assert ratio_small == pytest.approx(1.0, abs=0.03)
    assert spread_small / skill_small == pytest.approx(np.sqrt(3 / 4), abs=0.03)


def test_under_dispersed_ensemble_undercovers():
    rng = np.random.default_rng(5)
    samples, x = _calibrated(rng, 40, scale=0.3)
    assert pb.coverage(samples, x, 0.9) < 0.5
    assert pb.spread_skill(samples, x)[0] < 0.5


def test_rank_histogram_flat_for_exchangeable_draws_and_u_shaped_when_under_dispersed():
    rng = np.random.default_rng(6)
    samples, x = _calibrated(rng, 9, shape=(2000, 5))
    counts = pb.rank_histogram(samples, x)
    assert counts.shape == (10,) and counts.sum() == x.size
    # flat: a chi-square test of uniformity does not reject
    assert stats.chisquare(counts).pvalue > 0.01
    narrow, xn = _calibrated(rng, 9, shape=(2000, 5), scale=0.3)
    u = pb.rank_histogram(narrow, xn)
    assert u[0] > 3 * u[5] and u[-1] > 3 * u[5]
    assert stats.chisquare(u).pvalue < 1e-6


def test_ensemble_scores_of_a_record():
    rng = np.random.default_rng(7)
    samples, x = _calibrated(rng, 30, shape=(100, 3))
    mask = np.zeros(100, dtype=bool)
    mask[::5] = True
    out = pb.ensemble_scores(samples, x, mask)
    assert out["crps_kind"] == pb.ENSEMBLE and out["crps_members"] == 30
    assert out["crps"] == pytest.approx(pb.crps_entries(samples, x).mean())
    assert len(out["rank_histogram"]) == 31 and sum(out["rank_histogram"]) == x.size
    # the ensemble's CRPS beats its own mean scored as a point (the spread term pays)
    assert out["crps"] < pb.point_scores(samples.mean(axis=0), x, mask)["crps"]
    assert set(out) == set(pb.point_scores(x, x, mask))


def test_a_lost_ensemble_scores_nan_and_counts_no_ranks():
    rng = np.random.default_rng(8)
    samples, x = _calibrated(rng, 5, shape=(20, 3))
    samples[:, 10:] = np.nan  # the ensemble lost from step 10
    with np.errstate(invalid="ignore"):
        out = pb.ensemble_scores(samples, x, np.zeros(20, dtype=bool))
    assert np.isnan(out["crps"]) and np.isnan(out["coverage_90"]) and np.isnan(out["spread_skill"])
    assert out["rank_histogram"] is None and out["crps_kind"] == pb.ENSEMBLE


def test_the_fewest_members_that_can_reach_a_nominal_coverage():
    """S exchangeable draws of the truth's own law cover it at the nominal level from
    ``nominal_from`` members on (3 for 50%, 19 for 90%); with fewer the interval is clipped to
    the extreme members and covers (S - 1) / (S + 1), less than nominal."""
    rng = np.random.default_rng(0)
    for level, fewest in ((0.5, 3), (0.9, 19)):
        assert pb.nominal_from(level) == fewest
        for members, expected in ((fewest, level), (fewest - 1, (fewest - 2) / fewest)):
            draws = rng.standard_normal((members, 20000, 1))
            truth = rng.standard_normal((20000, 1))
            assert pb.coverage(draws, truth, level) == pytest.approx(expected, abs=0.01)

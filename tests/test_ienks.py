"""The iterative ensemble Kalman smoother: shortened published twins (DAPPER's Sakov 2012
and Bocquet 2012 Lorenz-63) and the iEnKS beating the EnKF there, the algebra against
the Kalman update on a linear model (one Gauss-Newton step is exact; the bundle variant
agrees with the transform one), the windows, and the two methods (shapes, determinism,
batch independence, diagnostics, samples, parameter recovery, the conformance check)."""

from __future__ import annotations

import numpy as np
import pytest
from test_enkf import _fitted, _lorenz_batch, _rmse

from pidm_bench.core.kinds import PROCESS
from pidm_bench.core.registry import get_method
from pidm_bench.execution.conformance import check_plugin
from pidm_bench.methods.ensemble import perturbed_obs_analysis
from pidm_bench.methods.ensemble.ienks import (
    SmootherSettings,
    _mean_preserving_rotation,
    run_smoother,
    windows,
)
from pidm_bench.methods.ensemble.twin import (
    bocquet2012_lorenz63,
    run_ienks_twin,
    run_twin,
    sakov2012_lorenz63,
)
from pidm_bench.methods.ienks import AugmentedIEnKS, IEnKS
from pidm_bench.science.integrators import rk4_integrate
from pidm_bench.systems import get_system

LORENZ = get_system("lorenz63")
DAPPER = SmootherSettings(lag=1, shift=1, iterations=10, tolerance=1e-5, inflation=1.02, rotate=True)


# --- published twins (shortened: 300 cycles, 2 seeds) -----------------------------------


def test_ienks_reproduces_sakov2012_and_beats_the_enkf_there():
    """DAPPER's sakov2012: iEnKS N = 10 rmse.a 0.31 (full runs here: 0.305); the EnKF with
    the same 10 members 0.65 (perturbed obs) or 0.60 (square root): the iEnKS halves it."""
    setup = sakov2012_lorenz63(cycles=300)
    ienks = run_ienks_twin(setup, n_members=10, settings=DAPPER, seeds=[0, 1])
    enkf = run_twin(setup, n_members=10, inflation=1.04, seeds=[0, 1])
    assert ienks.lost == 0 and enkf.lost == 0
    assert 0.25 < ienks.analysis < 0.38, ienks
    assert ienks.analysis < 0.6 * enkf.analysis, (ienks.analysis, enkf.analysis)
    # the smoothed mean at every step is better still than the window-end analyses
    assert ienks.smoother_all < ienks.analysis


def test_ienks_reproduces_bocquet2012():
    """DAPPER's bocquet2012 (R = I): iEnKS N = 10 rmse.a 0.22 (full runs here: 0.208)."""
    scores = run_ienks_twin(bocquet2012_lorenz63(cycles=300), n_members=10, settings=DAPPER, seeds=[0, 1])
    assert scores.lost == 0
    assert 0.17 < scores.analysis < 0.27, scores


def test_a_longer_window_lowers_the_smoothed_error():
    """Lag 2 sees one more cycle after each state than lag 1 (Bocquet and Sakov 2014; full
    runs of 1000 cycles, 4 seeds: 0.242 and 0.215 on Sakov 2012)."""
    setup = sakov2012_lorenz63(cycles=150)
    short = run_ienks_twin(setup, n_members=10, settings=DAPPER, seeds=[0])
    longer = SmootherSettings(lag=2, shift=1, iterations=10, tolerance=1e-5, inflation=1.02, rotate=True)
    assert run_ienks_twin(setup, n_members=10, settings=longer, seeds=[0]).smoother_all < short.smoother_all


# --- the algebra ---------------------------------------------------------------------------


def _linear_case(bundle: float):
    """A damped rotation in 3 components, first two observed at step 3 only (lag 3)."""
    a = np.array([[-0.1, 1.0, 0.0], [-1.0, -0.1, 0.0], [0.0, 0.0, -0.2]])

    def forecast(e, k, trials):
        return rk4_integrate(lambda x, p: x @ a.T, e, None, 0.2)

    rng = np.random.default_rng(4)
    prior = rng.normal(size=(2, 8, 3)) * [1.0, 2.0, 0.5] + [1.0, 0.0, 2.0]
    mask = np.zeros((2, 4), bool)
    mask[:, 3] = True
    y = np.full((2, 4, 2), np.nan)
    y[:, 3] = rng.normal(size=(2, 2))
    settings = SmootherSettings(lag=3, shift=3, iterations=5, tolerance=1e-12, bundle=bundle)
    result = run_smoother(prior, forecast, y, mask, np.array([0.5, 0.8]), [rng, rng], settings)
    forecast_end = prior
    for k in range(3):
        forecast_end = forecast(forecast_end, k, None)
    return result, forecast_end, y[:, 3]


@pytest.mark.parametrize("bundle", [1.0, 1e-4])
def test_on_a_linear_model_one_gauss_newton_step_is_the_kalman_update(bundle):
    """Linear model, Gaussian prior: the cost is quadratic, so the first step lands on the
    minimum (the second is ~0 and stops the iterations), and the window-end analysis mean
    is the Kalman update of the forecast mean with the forecast ensemble's covariance."""
    result, forecast_end, y_end = _linear_case(bundle)
    assert result.iterations[:, 0].tolist() == [2, 2]
    expected = perturbed_obs_analysis(
        forecast_end, y_end, np.array([[0.5, 0.8]] * 2), np.zeros((2, 8, 2)), observed=np.array([0, 1])
    ).mean(axis=1)
    np.testing.assert_allclose(result.analysis_end[:, 0], expected, rtol=1e-6, atol=1e-6)
    # the smoothed mean at the window end is the propagated smoothed start: the same state
    np.testing.assert_allclose(result.mean[:, 3], expected, rtol=1e-6, atol=1e-6)


def test_the_step_control_halves_an_overshooting_gauss_newton_step():
    """x -> x^3 observed at 8 from a prior near 1: the first linearised step lands near 3.3
    (x^3 near 37); halving it gives 9.6 at the window end after two iterations, where plain
    Gauss-Newton is still at 13.2; with more iterations both reach the minimum near 8."""
    prior = 1.0 + 0.3 * np.random.default_rng(0).standard_normal((1, 20, 1))
    y, mask = np.array([[[np.nan], [8.0]]]), np.array([[False, True]])

    def end_state(backtrack: bool, iterations: int) -> float:
        settings = SmootherSettings(lag=1, shift=1, iterations=iterations, backtrack=backtrack)
        result = run_smoother(
            prior, lambda e, k, t: e**3, y, mask, np.array([0.1]), [np.random.default_rng(1)], settings
        )
        return float(result.mean[0, 1, 0])

    assert abs(end_state(True, 2) - 8.0) < 0.5 * abs(end_state(False, 2) - 8.0)
    assert abs(end_state(True, 6) - 8.0) < 0.05 and abs(end_state(False, 6) - 8.0) < 0.05


def test_the_rotation_is_orthogonal_and_keeps_the_mean():
    rotation = _mean_preserving_rotation(np.random.default_rng(3), 7)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(7), atol=1e-12)
    np.testing.assert_allclose(rotation @ np.ones(7), np.ones(7), atol=1e-12)
    assert not np.allclose(rotation, np.eye(7))


def test_windows_cover_every_step_once_and_assimilate_every_observation_once():
    for n_steps, lag, shift in ((1000, 20, 10), (1000, 7, 3), (11, 4, 4), (5, 10, 1)):
        plan = windows(n_steps, lag, shift)
        new = np.concatenate([np.arange(first, end + 1) for _, first, end in plan])
        np.testing.assert_array_equal(new, np.arange(n_steps))
        assert plan[-1][2] == n_steps - 1 and all(end - start <= lag for start, _, end in plan)
    with pytest.raises(ValueError, match="shift"):
        SmootherSettings(lag=2, shift=3)


def test_without_observations_the_smoother_is_a_pure_ensemble_forecast():
    def forecast(e, k, trials):
        return rk4_integrate(LORENZ.vector_field, e, np.asarray(LORENZ.canonical_params), 0.05)

    rng = np.random.default_rng(0)
    initial = rng.normal([0.0, 0.0, 25.0], 5.0, size=(2, 6, 3))
    settings = SmootherSettings(lag=8, shift=3, inflation=1.5)
    result = run_smoother(
        initial,
        forecast,
        np.full((2, 30, 3), np.nan),
        np.zeros((2, 30), bool),
        np.ones(3),
        [rng, rng],
        settings,
    )
    ensemble = initial
    for k in range(30):
        np.testing.assert_allclose(result.mean[:, k], ensemble.mean(axis=1), rtol=1e-12)
        ensemble = forecast(ensemble, k, None)
    assert result.iterations.sum() == 0


# --- the methods ---------------------------------------------------------------------------


def _interpolation_floor(batch) -> np.ndarray:
    interp = np.stack(
        [
            np.stack([np.interp(batch.times, batch.times[m], obs[m, c]) for c in range(3)], axis=-1)
            for m, obs in zip(batch.mask, batch.y, strict=True)
        ]
    )
    return _rmse(interp, batch.truth)


# The method tests run the cpu profile's 50 members: the smoke profile's 16 lose the track
# of one of these trials for a while (iEnKS and EnKF alike), which says nothing of the code.


def test_ienks_tracks_lorenz63_deterministically_and_batch_independently():
    """Far better than interpolating the observations and level with the EnKF or better on
    these trials (measured: 1.43 / 3.09 / 0.11 against the EnKF's 1.73 / 3.34 / 0.09)."""
    batch = _lorenz_batch(n_trials=3, n_steps=400)
    enkf = _rmse(_fitted(get_method("enkf"), batch, "cpu").reconstruct(batch).states, batch.truth)
    method = _fitted(IEnKS, batch, "cpu")
    out = method.reconstruct(batch)
    rmse = _rmse(out.states, batch.truth)
    assert np.all(rmse < 0.6 * _interpolation_floor(batch)), rmse
    assert np.mean(rmse) < 1.1 * np.mean(enkf), (rmse, enkf)
    np.testing.assert_array_equal(method.reconstruct(batch).states, out.states)
    single = batch.subset([1])
    np.testing.assert_allclose(method.reconstruct(single).states[0], out.states[1], rtol=1e-10)
    assert out.samples.shape == (3, 50, 400, 3) and out.samples.dtype == np.float32
    np.testing.assert_allclose(out.samples.mean(axis=1), out.states, rtol=1e-4, atol=1e-4)
    d = out.diagnostics[0]
    assert not d["diverged"] and d["windows"] == len(
        windows(400, method.config["lag"], method.config["shift"])
    )
    assert 1 <= d["iterations_mean"] <= d["iterations_max"] <= method.config["iterations"]


def test_augmented_ienks_recovers_the_parameters_without_the_true_ones():
    """Measured MAPE per parameter under 2.5% on all three trials (the midpoint's 0-20%)."""
    batch = _lorenz_batch(n_trials=3, n_steps=600, seed=1, oracle=False)
    params = np.array([[10.0, 28.0, 8.0 / 3.0], [9.0, 32.0, 2.5], [11.0, 25.0, 3.0]])
    out = _fitted(AugmentedIEnKS, batch, "cpu").reconstruct(batch)
    assert out.params.shape == (3, 3) and out.samples.shape == (3, 50, 600, 3)
    mape = np.abs(out.params - params) / params * 100
    prior = np.abs(LORENZ.midpoint_params() - params) / params * 100
    assert np.mean(mape[:, 1]) < 3.0 and np.mean(mape) < 0.3 * np.mean(prior), (mape, prior)


def test_registered_with_the_ensemble_methods_profiles():
    assert get_method("ienks") is IEnKS and get_method("ienks-aug") is AugmentedIEnKS
    assert IEnKS.capabilities.oracle and not AugmentedIEnKS.capabilities.oracle
    assert AugmentedIEnKS.capabilities.estimates_parameters and IEnKS.capabilities.probabilistic
    enkf = get_method("enkf")
    for system in ("lorenz63", "rabinovich_fabrikant"):
        cpu = IEnKS.default_config("cpu", get_system(system))
        assert cpu["substeps"] == enkf.default_config("cpu", get_system(system))["substeps"]
        assert cpu["members"] == 50 and cpu["inflation"] == 1.02
    # one fitted climatology for the whole ensemble family
    identity = {str(c(LORENZ, c.default_config("cpu", LORENZ)).fit_identity()) for c in (IEnKS, enkf)}
    assert len(identity) == 1


@pytest.mark.parametrize("name", ["ienks", "ienks-aug"])
def test_conformance_check_passes_at_the_smoke_profile(name):
    problems, notes = check_plugin(name, "lorenz63", "smoke", isolation=PROCESS)
    assert problems == [], problems

"""The ensemble baselines: published twin-experiment scores (DAPPER / Sakov et al. 2012),
seed-independent equivalences (no observations = pure forecast, smoother = filter at the
last step, Kalman filter and RTS smoother on a linear model), divergence handling, and the
Method wrappers (determinism, batch independence, parameter estimation, fit/save/load),
and the augmented smoother against the augmented filter on Lorenz-63 validation trials
(never the test files); everything before that runs outside the benchmark's datasets."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pidm_bench.core.interface import ObservationBatch, TrainingData
from pidm_bench.core.registry import get_method
from pidm_bench.data.api import load_validation_trials
from pidm_bench.data.batching import make_batch, make_training_data
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.methods.enkf import AugmentedEnKF, AugmentedEnKS, EnKF, EnKS
from pidm_bench.methods.ensemble import (
    Climatology,
    FilterSettings,
    deterministic_analysis,
    perturbed_obs_analysis,
    rts_gain,
    rts_smooth,
    run_filter,
)
from pidm_bench.methods.ensemble.twin import lorenz63_smoother_check, run_twin, sakov2012_lorenz63
from pidm_bench.science.integrators import rk4_integrate
from pidm_bench.science.metrics import mape
from pidm_bench.systems import SYSTEM_NAMES, get_system
from pidm_bench.tuning import rmse_per_trial

if TYPE_CHECKING:  # imported only for the annotation: pytest would collect a Test* class
    from pidm_bench.data.store import TestSet

LORENZ = get_system("lorenz63")


# --- published scores -------------------------------------------------------------------


def test_stochastic_enkf_reproduces_sakov2012_lorenz63():
    """DAPPER's sakov2012 table: EnKF('PertObs', N=100, infl=1.01) -> rmse.a 0.56 (4 seeds x
    1000 cycles, the length of DAPPER's own run)."""
    scores = run_twin(sakov2012_lorenz63(cycles=1000), n_members=100, inflation=1.01, seeds=[0, 1, 2, 3])
    assert scores.lost == 0
    assert abs(scores.analysis - 0.56) < 0.03, scores


def test_rts_smoother_roughly_halves_filter_error_on_lorenz63():
    """enkf_reference_scores.md: dko 10, R = 2I, N = 20, infl 1.02; square-root filter 0.35
    and RTS smoother 0.17 over every step; the stochastic filter is somewhat higher."""
    scores = run_twin(
        lorenz63_smoother_check(cycles=500), n_members=20, inflation=1.02, seeds=[0, 1], smoother=True
    )
    assert scores.lost == 0
    assert 0.30 < scores.filter_all < 0.45, scores
    assert 0.12 < scores.smoother_all < 0.22, scores
    assert scores.smoother_all < 0.6 * scores.filter_all


# --- equivalences (independent of the seed) ----------------------------------------------


def _lorenz_forecast(h: float = 0.05):
    params = np.asarray(LORENZ.canonical_params)
    return lambda e: rk4_integrate(LORENZ.vector_field, e, params, h)


def test_without_observations_the_filter_is_a_pure_ensemble_forecast():
    rng = np.random.default_rng(0)
    initial = rng.normal([0.0, 0.0, 25.0], 5.0, size=(2, 8, 3))
    n_steps = 40
    forecast = _lorenz_forecast()
    result = run_filter(
        initial,
        forecast,
        np.full((2, n_steps, 3), np.nan),
        np.zeros((2, n_steps), bool),
        np.ones(3),
        [np.random.default_rng(s) for s in (1, 2)],
        FilterSettings(inflation=1.5, keep_gains=True),
    )
    ensemble = initial
    for k in range(n_steps):
        np.testing.assert_array_equal(result.mean_a[:, k], ensemble.mean(axis=1))
        ensemble = forecast(ensemble)
    np.testing.assert_array_equal(result.mean_a, result.mean_f)
    assert result.analyses.tolist() == [0, 0]


def test_denkf_moves_the_mean_by_the_kalman_update_and_the_anomalies_by_half_the_gain():
    """Sakov and Oke (2008): mean^a = mean^f + K (y - H mean^f) exactly, and the analysis
    covariance is the Kalman one, (I - K H) P, plus K H P H^T K^T / 4 (the half gain's
    second-order term), to rounding."""
    rng = np.random.default_rng(4)
    ensemble = rng.normal(size=(2, 15, 4)) * [1.0, 2.0, 0.5, 3.0]
    y, obs_std = rng.normal(size=(2, 2)), np.array([[0.7, 1.3]] * 2)
    analysis = deterministic_analysis(ensemble, y, obs_std)
    for b in range(2):
        mean, cov = ensemble[b].mean(axis=0), np.cov(ensemble[b], rowvar=False)
        gain = cov[:, :2] @ np.linalg.inv(cov[:2, :2] + np.diag(obs_std[b] ** 2))
        np.testing.assert_allclose(analysis[b].mean(axis=0), mean + gain @ (y[b] - mean[:2]), rtol=1e-10)
        kh = np.zeros((4, 4))
        kh[:, :2] = gain
        expected = (np.eye(4) - kh) @ cov + kh @ cov @ kh.T / 4
        np.testing.assert_allclose(np.cov(analysis[b], rowvar=False), expected, rtol=1e-9, atol=1e-12)
    inflated = deterministic_analysis(ensemble, y, obs_std, inflation=1.2)
    np.testing.assert_allclose(
        inflated - inflated.mean(axis=1, keepdims=True),
        1.2 * (analysis - analysis.mean(axis=1, keepdims=True)),
        rtol=1e-10,
    )


def test_analysis_mean_is_the_kalman_update_with_the_sample_covariance():
    """Centred perturbations make the mean update exact, whatever the draws; inflation
    leaves the mean alone and scales the anomalies."""
    rng = np.random.default_rng(3)
    ensemble = rng.normal(size=(3, 12, 4)) * [1.0, 2.0, 0.5, 3.0]
    y, obs_std = rng.normal(size=(3, 2)), np.array([[0.7, 1.3]] * 3)
    noise = rng.normal(size=(3, 12, 2))
    plain = perturbed_obs_analysis(ensemble, y, obs_std, noise)
    inflated = perturbed_obs_analysis(ensemble, y, obs_std, noise, inflation=1.1)
    for b in range(3):
        mean, cov = ensemble[b].mean(axis=0), np.cov(ensemble[b], rowvar=False)
        gain = cov[:, :2] @ np.linalg.inv(cov[:2, :2] + np.diag(obs_std[b] ** 2))
        np.testing.assert_allclose(plain[b].mean(axis=0), mean + gain @ (y[b] - mean[:2]), rtol=1e-10)
    np.testing.assert_allclose(inflated.mean(axis=1), plain.mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(
        inflated - inflated.mean(axis=1, keepdims=True),
        1.1 * (plain - plain.mean(axis=1, keepdims=True)),
        rtol=1e-10,
    )


def test_smoother_equals_filter_at_the_last_step():
    batch = _lorenz_batch(n_trials=2, n_steps=120)
    filtered = _fitted(EnKF, batch).reconstruct(batch).states
    smoothed = _fitted(EnKS, batch).reconstruct(batch).states
    np.testing.assert_array_equal(smoothed[:, -1], filtered[:, -1])
    assert not np.allclose(smoothed[:, :-1], filtered[:, :-1])


def _kalman_rts(model, obs_rows, obs_var, mean0, cov0, y, mask):
    """The exact Kalman filter and RTS smoother of x_{k+1} = M x_k, y_k = H x_k + N(0, R)."""
    n_steps, n = len(mask), len(mean0)
    h, r = np.eye(n)[obs_rows], obs_var * np.eye(len(obs_rows))
    mf, pf, ma, pa = (
        np.empty((n_steps, n)),
        np.empty((n_steps, n, n)),
        np.empty((n_steps, n)),
        np.empty((n_steps, n, n)),
    )
    mean, cov = mean0, cov0
    for k in range(n_steps):
        if k:
            mean, cov = model @ mean, model @ cov @ model.T
        mf[k], pf[k] = mean, cov
        if mask[k]:
            gain = cov @ h.T @ np.linalg.inv(h @ cov @ h.T + r)
            mean, cov = mean + gain @ (y[k] - h @ mean), (np.eye(n) - gain @ h) @ cov
        ma[k], pa[k] = mean, cov
    ms = ma.copy()
    for k in range(n_steps - 2, -1, -1):
        gain = pa[k] @ model.T @ np.linalg.inv(pf[k + 1])
        ms[k] = ma[k] + gain @ (ms[k + 1] - mf[k + 1])
    return ma, ms, pa


def test_linear_gaussian_model_matches_kalman_filter_and_rts_smoother():
    """A damped rotation observed in its first component only: with many members the
    stochastic EnKF and the ensemble RTS smoother approach the exact KF and RTS means."""
    a = np.array([[-0.1, 1.0], [-1.0, -0.1]])
    h_step = 0.2

    def forecast(e):
        return rk4_integrate(lambda x, p: x @ a.T, e, None, h_step)

    model = forecast(np.eye(2)[None])[0].T  # RK4 of a linear ODE is the linear map M
    n_steps, obs_var, members = 60, 0.25, 4000
    rng = np.random.default_rng(11)
    truth = np.empty((n_steps, 2))
    truth[0] = rng.normal(size=2) + [2.0, 0.0]
    for k in range(1, n_steps):
        truth[k] = model @ truth[k - 1]
    mask = np.zeros(n_steps, bool)
    mask[3::5] = True
    y = truth[:, :1] + np.sqrt(obs_var) * rng.normal(size=(n_steps, 1))
    initial = [2.0, 0.0] + rng.normal(size=(1, members, 2))
    result = run_filter(
        initial,
        forecast,
        np.where(mask[:, None], y, np.nan)[None],
        mask[None],
        np.array([np.sqrt(obs_var)]),
        [np.random.default_rng(5)],
        FilterSettings(keep_gains=True),
    )
    ma, ms, pa = _kalman_rts(model, [0], obs_var, np.array([2.0, 0.0]), np.eye(2), y, mask)
    post_std = np.sqrt(np.einsum("kii->ki", pa))
    assert np.max(np.abs(result.mean_a[0] - ma) / post_std) < 0.15
    smoothed = rts_smooth(result.mean_a, result.mean_f, result.gains)[0]
    assert np.max(np.abs(smoothed - ms) / post_std) < 0.15
    # The smoother beats the filter on the truth, as it must for a linear-Gaussian model.
    assert np.mean((smoothed - truth) ** 2) < np.mean((result.mean_a[0] - truth) ** 2)


# --- divergence handling -----------------------------------------------------------------


def test_blown_up_members_are_reset_and_lost_ensembles_are_flagged():
    """Trial 0 loses one member at step 5 (reset, counted; its backward gain links only the
    members that were propagated); trial 1 loses every member at step 8 (NaN from there,
    flagged); trial 2 is untouched and equals its run alone."""
    base = _lorenz_forecast()
    step = {"k": 0}
    at_reset = {}

    def forecast(e):
        step["k"] += 1
        out = base(e)
        if step["k"] == 5:
            out[0, 3] = np.inf
            at_reset.update(previous=e[0].copy(), forecast=out[0].copy())
        if step["k"] == 8:
            out[1] = 1e9
        return out

    rng = np.random.default_rng(0)
    initial = rng.normal([0.0, 0.0, 25.0], 3.0, size=(3, 10, 3))
    mask = np.zeros((3, 30), bool)
    mask[:, ::4] = True
    y = np.where(mask[..., None], 1.0, np.nan) * np.array([0.0, 1.0, 24.0])
    settings = FilterSettings(inflation=1.02, blowup_bound=5000.0, keep_gains=True)
    result = run_filter(
        initial, forecast, y, mask, np.ones(3), [np.random.default_rng(s) for s in range(3)], settings
    )
    assert result.resets.tolist() == [1, 0, 0]
    assert result.lost_at.tolist() == [-1, 8, -1]
    assert np.all(np.isfinite(result.mean_a[[0, 2]]))
    assert np.all(np.isfinite(result.mean_a[1, :8])) and np.all(np.isnan(result.mean_a[1, 8:]))
    good = np.arange(10) != 3
    expected = rts_gain(at_reset["previous"][None, good], at_reset["forecast"][None, good])[0]
    np.testing.assert_allclose(result.gains[0, 4], expected, rtol=1e-10)
    alone = run_filter(initial[2:], base, y[2:], mask[2:], np.ones(3), [np.random.default_rng(2)], settings)
    np.testing.assert_allclose(result.mean_a[2], alone.mean_a[0], rtol=1e-12)


# --- the Method wrappers -----------------------------------------------------------------


def _lorenz_batch(n_trials: int, n_steps: int, seed: int = 0, oracle: bool = True) -> ObservationBatch:
    """Lorenz-63 trials at dt 0.05 (truth by RK4 in 10 sub-steps from spun-up states), 10%
    of steps observed with noise std 1 in every channel; ``truth`` and ``true_params``
    ride along for scoring."""
    rng = np.random.default_rng(seed)
    params = np.array([[10.0, 28.0, 8.0 / 3.0], [9.0, 32.0, 2.5], [11.0, 25.0, 3.0]])[: n_trials % 3 or 3]
    params = np.resize(params, (n_trials, 3))
    x = rng.normal([0.0, 0.0, 25.0], 5.0, size=(n_trials, 3))
    for _ in range(200):
        x = rk4_integrate(LORENZ.vector_field, x, params, 0.05, 10)
    truth = np.empty((n_trials, n_steps, 3))
    for k in range(n_steps):
        truth[:, k] = x
        x = rk4_integrate(LORENZ.vector_field, x, params, 0.05, 10)
    mask = rng.random((n_trials, n_steps)) < 0.1
    y = np.where(mask[..., None], truth + rng.normal(size=truth.shape), np.nan)
    norm = Normalisation.fit(truth, params)
    batch = ObservationBatch(
        system=LORENZ,
        times=np.arange(n_steps) * 0.05,
        mask=mask,
        y=y,
        y_norm=norm.normalise_states(y),
        noise_std=np.ones(3),
        noise_std_norm=0.05,
        normalisation=norm,
        seeds=np.arange(n_trials) + 100 + seed,
        true_params=params if oracle else None,
    )
    batch.truth = truth  # only for the tests' scoring
    return batch


@dataclass
class _Split:
    """The part of a TrainingSet that ``fit`` uses."""

    states: np.ndarray
    data_hash: str = "test"

    def __len__(self) -> int:
        return len(self.states)


@lru_cache(maxsize=1)
def _training_states() -> np.ndarray:
    return _lorenz_batch(n_trials=6, n_steps=300, seed=99).truth


def _climatology_data() -> TrainingData:
    return TrainingData(
        system=LORENZ,
        normalisation=Normalisation.fit(_training_states(), np.ones((6, 3))),
        loader=lambda split, n: _Split(_training_states()[:n]),
    )


def _fitted(cls, batch: ObservationBatch, profile: str = "smoke", **overrides):
    config = {**cls.default_config(profile, batch.system), **overrides}
    method = cls(batch.system, config)
    method.climatology = Climatology.from_trajectories(_climatology_data().load("train", 4).states, 5)
    return method


def test_every_system_states_its_substeps_and_the_profiles_differ_where_the_paper_does():
    for name in SYSTEM_NAMES:
        system = get_system(name)
        for profile in ("smoke", "cpu", "paper"):
            assert EnKF.default_config(profile, system)["substeps"] >= 1
    paper = EnKF.default_config("paper", get_system("rabinovich_fabrikant"))
    assert paper["state_clip"] == 50.0 and paper["regularisation"] == 1e-4
    assert EnKF.default_config("cpu", LORENZ)["members"] == 50
    assert EnKF.capabilities.oracle and EnKS.capabilities.oracle
    assert not AugmentedEnKF.capabilities.oracle and AugmentedEnKF.capabilities.estimates_parameters


def test_filter_and_smoother_track_lorenz63_and_are_deterministic_and_batch_independent():
    """Far better than interpolating the observations (gaps of several Lyapunov times let
    any filter lose the track for a while), the smoother better still; the same seeds give
    the same output, and a trial alone gives what it gives inside a batch."""
    batch = _lorenz_batch(n_trials=3, n_steps=400)
    interp = np.stack(
        [
            np.stack([np.interp(batch.times, batch.times[m], obs[m, c]) for c in range(3)], axis=-1)
            for m, obs in zip(batch.mask, batch.y, strict=True)
        ]
    )
    floor = _rmse(interp, batch.truth)
    scores = {}
    for cls in (EnKF, EnKS):
        method = _fitted(cls, batch)
        out = method.reconstruct(batch)
        scores[cls.name] = _rmse(out.states, batch.truth)
        assert np.all(scores[cls.name] < 0.6 * floor), (cls.name, scores[cls.name], floor)
        np.testing.assert_array_equal(method.reconstruct(batch).states, out.states)
        single = batch.subset([1])
        np.testing.assert_allclose(method.reconstruct(single).states[0], out.states[1], rtol=1e-10)
        assert [d["diverged"] for d in out.diagnostics] == [False] * 3
        assert all(d["analyses"] == int(m.sum()) for d, m in zip(out.diagnostics, batch.mask, strict=True))
    assert np.mean(scores["enks"]) < np.mean(scores["enkf"])


def _rmse(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-trial RMSE after the first 100 steps (the climatological start)."""
    return np.sqrt(np.mean((estimate[:, 100:] - truth[:, 100:]) ** 2, axis=(1, 2)))


def test_observation_at_step_zero_is_assimilated():
    batch = _lorenz_batch(n_trials=1, n_steps=30)
    batch.mask[0, 0] = True
    batch.y[0, 0] = batch.truth[0, 0]
    out = _fitted(EnKF, batch).reconstruct(batch)
    # A climatological ensemble (spread ~8) lands within a few noise std of the observation.
    assert np.max(np.abs(out.states[0, 0] - batch.truth[0, 0])) < 3.0


def test_augmented_filter_estimates_the_parameters():
    batch = _lorenz_batch(n_trials=3, n_steps=600, seed=1, oracle=False)
    params = np.array([[10.0, 28.0, 8.0 / 3.0], [9.0, 32.0, 2.5], [11.0, 25.0, 3.0]])
    out = _fitted(AugmentedEnKF, batch, members=30).reconstruct(batch)
    assert out.params.shape == (3, 3) and out.states.shape == batch.truth.shape
    mape = np.abs(out.params - params) / params * 100
    prior_mape = np.abs(LORENZ.midpoint_params() - params) / params * 100
    assert np.mean(mape) < 0.5 * np.mean(prior_mape), (mape, prior_mape)
    assert np.mean(mape[:, 1]) < 5.0  # rho, the best-constrained parameter


def test_fit_save_load_round_trip_and_shared_climatology(tmp_path):
    method = EnKF(LORENZ, EnKF.default_config("smoke", LORENZ))
    facts = method.fit(_climatology_data())
    stride = method.config["climatology_stride"]
    assert facts["trajectories"] == 4 and facts["climatology_states"] == 4 * len(range(0, 300, stride))
    method.save(tmp_path)
    restored = EnKF(LORENZ, method.config)
    restored.load(tmp_path)
    np.testing.assert_array_equal(restored.climatology.states, method.climatology.states)
    identities = {
        str(cls(LORENZ, cls.default_config("cpu", LORENZ)).fit_identity())
        for cls in (EnKF, EnKS, AugmentedEnKF, AugmentedEnKS)
    }
    assert len(identities) == 1
    with pytest.raises(RuntimeError, match="fit"):
        EnKF(LORENZ).reconstruct(_lorenz_batch(1, 10))


# --- the augmented smoother on validation trials ------------------------------------------


@lru_cache(maxsize=1)
def _lorenz_validation() -> tuple[TestSet, Climatology]:
    """Lorenz-63 validation trials observed with the benchmark protocol (never the test
    files) and the cpu profile's climatology of the training split."""
    method = AugmentedEnKF(LORENZ, AugmentedEnKF.default_config("cpu", LORENZ))
    method.fit(make_training_data("lorenz63", progress=False))
    return load_validation_trials("lorenz63"), method.climatology


def _validation_method(cls, **overrides):
    method = cls(LORENZ, {**cls.default_config("cpu", LORENZ), **overrides})
    method.climatology = _lorenz_validation()[1]
    return method


def test_augmented_smoother_is_a_registered_parameter_estimator_and_no_oracle():
    assert get_method("enks-aug") is AugmentedEnKS
    caps = AugmentedEnKS.capabilities
    assert caps.estimates_parameters and caps.trainable and not caps.oracle


def test_augmented_smoother_beats_the_augmented_filter_on_lorenz63_validation_trials():
    """val[0:30] without true parameters, each trial's smoother RMSE paired with its filter
    RMSE: the geometric mean of the ratios is below 0.9 and the smoother is the better of
    the two on at least two thirds of the trials; its parameter MAPE, averaged over
    parameters, is level with the filter's (the paired mean difference within three of its
    standard errors) and both are far below the midpoint estimator's.

    A claim about the mean over trials, not about every trial: the validation trajectories
    are regenerated from their seeds, and scipy's DOP853 combines its stages with np.dot (a
    BLAS gemv), which rounds differently under OpenBLAS's SkylakeX kernels than under the
    Haswell ones the manifest was built with; the transient turns that into other
    trajectories on the same attractor for the chaotic trials (4 of val[0:6]). Measured
    (Haswell kernels / SkylakeX kernels): geometric-mean ratio 0.72 / 0.71, smoother better
    on 27 / 29 of 30 trials, but below 0.9 times the filter on only 25 of 30 on both (83 /
    80 of 100 on val[0:100]; one trial of val[0:6] at 0.97 on SkylakeX, none on Haswell),
    so no per-trial margin holds; MAPE 3.8 against 3.8% / 3.1 against 3.2% (paired
    differences -0.06 +- 0.30 / -0.10 +- 0.39), on val[0:6] 1.9 against 3.1% / 2.7 against
    1.8%; the midpoint estimator's 13.2%. With the same trajectories the filter's and the
    smoother's RMSEs agree to 4e-6 under the two kernels: the filter does not amplify
    rounding."""
    val, _ = _lorenz_validation()
    trials = list(range(30))
    batch = make_batch(val, trials)
    assert batch.true_params is None
    filtered = _validation_method(AugmentedEnKF).reconstruct(batch)
    smoothed = _validation_method(AugmentedEnKS).reconstruct(batch)
    rmse_f = rmse_per_trial(filtered.states, val.states[trials])
    rmse_s = rmse_per_trial(smoothed.states, val.states[trials])
    log_ratio = np.log(rmse_s / rmse_f)
    assert np.exp(log_ratio.mean()) < 0.9, (rmse_s / rmse_f, rmse_f)
    assert np.sum(log_ratio < 0) >= 2 * len(trials) / 3, (rmse_s / rmse_f, rmse_f)
    mape_f = mape(filtered.params, val.params[trials]).mean(axis=1)
    mape_s = mape(smoothed.params, val.params[trials]).mean(axis=1)
    difference = mape_s - mape_f
    assert difference.mean() <= 3 * difference.std(ddof=1) / np.sqrt(len(trials)), (mape_s, mape_f)
    prior = mape(LORENZ.midpoint_params(), val.params[trials]).mean()
    assert max(mape_s.mean(), mape_f.mean()) < 0.5 * prior, (mape_s.mean(), mape_f.mean(), prior)


def test_smoothed_parameters_are_the_final_filter_mean_undamped_and_a_smoothed_track_damped():
    """A parameter's row of every backward gain is e_p: undamped, the smoothed parameter is
    constant in time and equals enkf-aug's estimate (the final filter mean); with the
    default damping it is a backward average of the filter's parameter track, so it moves
    less over time than that track (seen: 0.71 times its std after the first 100 steps),
    and the estimate is its time mean."""
    val, _ = _lorenz_validation()
    batch = make_batch(val, list(range(6)))
    dim = LORENZ.state_dim
    _, undamped, _ = _validation_method(AugmentedEnKS, smoother_damping=1.0)._run(batch, smooth=True)
    params = undamped[..., dim:]
    assert np.max(np.ptp(params, axis=1) / np.abs(params.mean(axis=1))) < 1e-8
    final = _validation_method(AugmentedEnKF).reconstruct(batch).params
    np.testing.assert_allclose(params[:, 0], final, rtol=1e-8)
    method = _validation_method(AugmentedEnKS)
    result, smoothed, _ = method._run(batch, smooth=True)
    track_s, track_f = smoothed[:, 100:, dim:], result.mean_a[:, 100:, dim:]
    assert track_s.std(axis=1).mean() < 0.8 * track_f.std(axis=1).mean()
    np.testing.assert_array_equal(method.reconstruct(batch).params, smoothed[..., dim:].mean(axis=1))


def test_augmented_smoother_is_deterministic_and_batch_independent():
    val, _ = _lorenz_validation()
    batch = make_batch(val, [3, 7, 8])
    method = _validation_method(AugmentedEnKS)
    out = method.reconstruct(batch)
    again = method.reconstruct(batch)
    np.testing.assert_array_equal(again.states, out.states)
    np.testing.assert_array_equal(again.params, out.params)
    alone = method.reconstruct(make_batch(val, [7]))
    np.testing.assert_allclose(alone.states[0], out.states[1], rtol=1e-10)
    np.testing.assert_allclose(alone.params[0], out.params[1], rtol=1e-10)
    assert alone.diagnostics[0] == out.diagnostics[1]
    assert [d["diverged"] for d in out.diagnostics] == [False] * 3

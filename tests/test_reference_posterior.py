"""The reference posterior and the energy distance: exact on a model whose posterior is
known in closed form, the forward map at the data solver's accuracy on a Lorenz-63 trial,
the truth inside its posterior, and the study end to end on a run's saved samples."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import pidm_bench
from pidm_bench.cli import main
from pidm_bench.data.api import load_test_set
from pidm_bench.data.regimes import load_regimes
from pidm_bench.execution import posterior_study
from pidm_bench.science.reference_posterior import (
    Observations,
    energy_distance,
    forward,
    posterior_mode,
    reference_posterior,
)
from pidm_bench.store.reconstructions import read_samples, samples_dir
from pidm_bench.store.results import results_file
from pidm_bench.systems import get_system


def _drift(x, p):
    """dx/dt = theta: x(t) = x0 + theta t, linear in (x0, theta), so the posterior under
    Gaussian noise and flat priors is exactly Gaussian (ordinary least squares)."""
    return np.broadcast_to(p, x.shape).copy()


DRIFT = dataclasses.replace(
    get_system("lorenz63"),
    name="drift",
    state_names=("x",),
    param_names=("theta",),
    vector_field=_drift,
    param_ranges={"id": ((-50.0, 50.0),), "ood": ((-50.0, 50.0),)},
)


def _drift_data(seed: int = 0) -> tuple[Observations, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    steps, dt, sigma = 60, 0.05, 0.3
    t = np.arange(steps) * dt
    y = (1.5 + 2.0 * t + sigma * rng.standard_normal(steps))[:, None]
    y[rng.random(steps) < 0.6] = np.nan  # sparse, as the suite's observations are
    seen = np.isfinite(y[:, 0])
    design = np.stack([np.ones(seen.sum()), t[seen]], axis=1)
    mean = np.linalg.lstsq(design, y[seen, 0], rcond=None)[0]
    cov = sigma**2 * np.linalg.inv(design.T @ design)
    return Observations(y=y, noise_std=np.array([sigma]), dt=dt, ranges=np.array([[-50.0, 50.0]])), mean, cov


def test_the_mode_and_the_draws_match_the_closed_form_posterior_of_a_linear_model():
    obs, mean, cov = _drift_data()
    mode, laplace = posterior_mode(DRIFT, obs, start=np.array([0.0, 0.0]), substeps=1)
    np.testing.assert_allclose(mode, mean, rtol=1e-6)
    np.testing.assert_allclose(laplace, cov, rtol=1e-4)
    ref = reference_posterior(
        DRIFT, obs, mode=mode, cov=laplace, proposals=20000, draws=4000, seed=1, substeps=1
    )
    z = np.column_stack([ref.states[:, 0, 0], ref.params[:, 0]])
    sd = np.sqrt(np.diag(cov))
    # Monte Carlo error of a mean from >= 4000 effective draws: a few hundredths of a std
    np.testing.assert_allclose(z.mean(axis=0), mean, atol=0.08 * sd.max())
    np.testing.assert_allclose(np.sqrt(np.diag(np.cov(z.T))), sd, rtol=0.08)
    assert ref.ess > 0.3 * ref.proposals  # the t proposal is close to a Gaussian posterior


def test_the_energy_distance_is_zero_between_draws_of_one_law_and_exact_for_points():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((400, 5, 2)), rng.standard_normal((400, 5, 2))
    assert abs(energy_distance(a, b)) < 0.02
    assert energy_distance(a, b + 1.0) > 0.5
    x, y = np.zeros((1, 5, 2)), np.full((1, 5, 2), 3.0)
    # one point each: no within terms; |x - y| is the root mean square over entries, 3
    assert energy_distance(x, y) == pytest.approx(6.0)
    # a point at the centre of a spread scores at least half the mean pairwise distance
    assert energy_distance(np.zeros((1, 5, 2)), a) > 0.4


def test_the_lorenz63_reference_holds_its_truth_and_its_forward_map_is_the_data_solvers():
    ts = load_test_set("lorenz63", "ood")
    trial = posterior_study.study_trials("lorenz63", "ood", 1)[0]
    at_truth = forward(
        ts.system, ts.states[trial][None, 0], ts.params[trial][None], steps=1000, dt=0.05, substeps=4
    )[0]
    assert np.max(np.abs(at_truth - ts.states[trial])) < 1e-4
    obs = posterior_study.observations_of(ts, trial)
    truth = np.concatenate([ts.states[trial][0], ts.params[trial]])
    mode, cov = posterior_mode(ts.system, obs, start=truth)
    ref = reference_posterior(ts.system, obs, mode=mode, cov=cov, proposals=2048, draws=500, seed=0)
    assert ref.ess > 50
    low, high = np.quantile(ref.params, [0.0005, 0.9995], axis=0)
    assert np.all((ts.params[trial] >= low) & (ts.params[trial] <= high))
    # the posterior's draws are nearer the truth than the observations' noise
    assert np.sqrt(np.mean((ref.states.mean(axis=0) - ts.states[trial]) ** 2)) < float(obs.noise_std.min())


def test_the_study_keeps_the_trials_float64_can_resolve():
    """Every Rossler trial (lambda_1 <= 0.1), no chaotic Lorenz-63 one (lambda_1 ~ 1 over 50
    time units: about 22 powers of ten), every Lorenz-63 fixed point."""
    chosen = posterior_study.study_trials("lorenz63", "id", 10)
    regimes = load_regimes()
    assert chosen and all(regimes[("lorenz63", "id", i)].label != "chaotic" for i in chosen)
    chaotic = [i for i in range(10) if regimes[("lorenz63", "id", i)].label == "chaotic"]
    ts = load_test_set("lorenz63", "id")
    assert chaotic and all(posterior_study.stretch_decades("lorenz63", "id", i, ts) > 15 for i in chaotic)
    assert posterior_study.study_trials("rossler", "id", 10) == list(range(10))


def test_the_study_scores_saved_samples_and_points_and_says_where_they_are_missing(tmp_path):
    results = tmp_path / "results"
    common = dict(
        systems="lorenz63", splits="ood", trials=1, profile="smoke", results_dir=results, progress=False
    )
    pidm_bench.evaluate("enkf-aug", save_samples=True, **common)
    pidm_bench.evaluate("linear-interp", save_reconstructions=True, **common)
    assert (
        read_samples(
            samples_dir(results_file(results, "smoke", "linear-interp", "lorenz63", "ood")), 0, DRIFT
        )
        is None
    )
    members = read_samples(
        samples_dir(results_file(results, "smoke", "enkf-aug", "lorenz63", "ood")), 0, get_system("lorenz63")
    )
    assert members is not None and members.shape[1:] == (1000, 3) and members.shape[0] > 1
    out = tmp_path / "out"
    code = main(
        ["posterior", "--results", str(results), "--profile", "smoke", "--out", str(out), "--trials", "1"]
        + ["--system", "lorenz63"]
        + ["--proposals", "2048", "--draws", "200"]
    )
    assert code == 0
    raw = json.loads((out / "posterior_reference.json").read_text())
    by_method = {d["method"]: d for d in raw["distances"]}
    assert set(by_method) == {"enkf-aug", "linear-interp"}
    assert by_method["linear-interp"]["members"] == 1 and by_method["enkf-aug"]["members"] == members.shape[0]
    (reference,) = raw["references"]
    assert reference["converged"] and reference["ess"] >= posterior_study.MIN_ESS
    floor = reference["floor"]
    assert all(d["distance"] > floor for d in raw["distances"])
    page = (out / "posterior_reference.md").read_text()
    assert "second reference draw" in page and "linear-interp" in page and "1 / 1" in page

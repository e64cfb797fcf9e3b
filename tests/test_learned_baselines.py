"""The learned baselines (csdi, gru-ode, esn, sda) on a smoke-sized Lorenz63 problem: shapes,
finiteness, determinism under a seed, independence of batch composition, checkpoints, and
the science each one must get right."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import torch

from pidm_bench.core.interface import ObservationBatch, TrainingData
from pidm_bench.data.cache import trajectories
from pidm_bench.data.generate import GeneratorSettings
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.splits import get_split
from pidm_bench.methods.common.observations import observe_split
from pidm_bench.methods.csdi import CSDI
from pidm_bench.methods.csdi.diffusion import QuadSchedule, random_cond_mask, window_owner, window_starts
from pidm_bench.methods.esn import ESN
from pidm_bench.methods.gru_ode import GRUODE
from pidm_bench.methods.interpolation import LinearInterp
from pidm_bench.methods.sda import SDA
from pidm_bench.systems import get_system
from pidm_bench.tuning import rmse_per_trial

# one worker runs this module: its module fixtures are built once (pytest-xdist loadgroup)
pytestmark = pytest.mark.xdist_group("learned_baselines")

SYSTEM = get_system("lorenz63")
METHODS = [CSDI, GRUODE, ESN, SDA]


class _Split:
    def __init__(self, states: np.ndarray, params: np.ndarray) -> None:
        self.states, self.params, self.data_hash = states, params, "test"

    def __len__(self) -> int:
        return len(self.states)


def make_problem(system_name: str, n_train: int = 16, n_val: int = 4, n_test: int = 6):
    """Training, validation and test-like trajectories of ``system_name`` (from the training
    stream's cache), the test ones observed with the benchmark protocol."""
    system = get_system(system_name)
    trajs = trajectories(system_name, get_split("train"), range(n_train + n_val + n_test), progress=False)
    states = np.stack([t.states for t in trajs])
    params = np.stack([t.params for t in trajs])
    norm = Normalisation.fit(states[:n_train], params[:n_train])
    cut = n_train + n_val
    splits = {
        "train": (states[:n_train], params[:n_train]),
        "val": (states[n_train:cut], params[n_train:cut]),
    }

    def loader(split, n):
        s, p = splits[split]
        return _Split(s[:n], p[:n])

    data = TrainingData(system=system, normalisation=norm, loader=loader)
    truth = states[cut:]
    mask, y_norm = observe_split(truth, norm, seed=7)
    batch = ObservationBatch(
        system=system,
        times=GeneratorSettings().kept_times,
        mask=mask,
        y=norm.denormalise_states(y_norm),
        y_norm=y_norm,
        noise_std=0.05 * norm.state_scale,
        noise_std_norm=0.05,
        normalisation=norm,
        seeds=np.arange(len(truth)) + 100,
    )
    return data, batch, truth


@pytest.fixture(scope="module")
def problem():
    """16 training, 4 validation and 6 test-like Lorenz63 trajectories."""
    return make_problem("lorenz63")


@pytest.fixture(scope="module")
def fitted(problem):
    data, _, _ = problem
    models = {}
    for cls in METHODS:
        m = cls(SYSTEM, cls.default_config("smoke", SYSTEM))
        m.fit(data)
        models[cls.name] = m
    return models


@pytest.mark.parametrize("name", [c.name for c in METHODS])
def test_finite_output_of_the_right_shape(problem, fitted, name):
    _, batch, truth = problem
    rec = fitted[name].reconstruct(batch)
    assert rec.states.shape == truth.shape
    assert np.all(np.isfinite(rec.states))
    if fitted[name].capabilities.probabilistic:
        n_samples = fitted[name].config["n_samples"]
        assert rec.samples.shape == (len(truth), n_samples) + truth.shape[1:]
        assert np.all(np.isfinite(rec.samples))


@pytest.mark.parametrize("name", [c.name for c in METHODS])
def test_deterministic_and_independent_of_the_batch(problem, fitted, name):
    _, batch, _ = problem
    method = fitted[name]
    first = method.reconstruct(batch).states
    np.testing.assert_array_equal(first, method.reconstruct(batch).states)
    alone = method.reconstruct(batch.subset([2])).states
    np.testing.assert_allclose(alone[0], first[2], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("cls", METHODS)
def test_checkpoint_round_trip(problem, fitted, cls, tmp_path):
    _, batch, _ = problem
    fitted[cls.name].save(tmp_path)
    fresh = cls(SYSTEM, cls.default_config("smoke", SYSTEM))
    fresh.load(tmp_path)
    sub = batch.subset([0])
    np.testing.assert_allclose(
        fresh.reconstruct(sub).states, fitted[cls.name].reconstruct(sub).states, rtol=1e-6, atol=1e-6
    )


def test_csdi_keeps_the_observations_and_samples_differ(problem, fitted):
    _, batch, _ = problem
    rec = fitted["csdi"].reconstruct(batch.subset([0, 1]))
    observed = batch.mask[:2]
    np.testing.assert_allclose(rec.states[observed], batch.y[:2][observed], rtol=1e-5, atol=1e-4)
    spread = rec.samples[:, :, ~observed[0]].std(axis=1)
    assert spread.mean() > 0


def test_csdi_schedule_masks_and_windows():
    sched = QuadSchedule(1e-4, 0.5, 50)
    assert sched.betas[0].item() == pytest.approx(1e-4, rel=1e-4)
    assert sched.betas[-1].item() == pytest.approx(0.5, rel=1e-5)
    mask = random_cond_mask((4000, 3, 10), torch.Generator().manual_seed(0))
    shares = mask.float().mean(dim=(1, 2))
    assert 0.45 < shares.mean().item() < 0.55  # hidden share uniform in [0, 1]
    assert shares.min().item() < 0.05 and shares.max().item() > 0.95
    starts = window_starts(1000, 100, 75)
    owner, pos = window_owner(1000, 100, starts)
    assert starts[-1] == 900 and np.all((pos >= 0) & (pos < 100))
    np.testing.assert_array_equal(starts[owner] + pos, np.arange(1000))


def test_gru_ode_learns_from_the_observations(problem):
    data, _, _ = problem
    m = GRUODE(SYSTEM, {**GRUODE.default_config("smoke", SYSTEM), "epochs": 6, "patience": 6})
    history = m.fit(data)["history"]
    assert history[-1]["val_loss"] < history[0]["val_loss"]


def test_esn_beats_linear_interpolation_where_its_forecast_spans_the_gaps():
    """Rossler: its slow rotation lets the closed loop forecast across the observation gaps
    (measured: 0.98 against linear-interp's 1.67 on this problem). On Lorenz63 at this size
    it does not (6.8 against 5.9: a 100-unit reservoir re-synchronised only at sparse, noisy
    observations); at the cpu profile it beats linear-interp on 6 of the 10 test conditions."""
    data, batch, truth = make_problem("rossler")
    system = get_system("rossler")
    esn = ESN(system, {**ESN.default_config("smoke", system), "n_train": 16, "n_val": 4})
    esn.fit(data)
    linear = LinearInterp(system, {}).reconstruct(batch).states
    esn_rmse = rmse_per_trial(esn.reconstruct(batch).states, truth).mean()
    assert esn_rmse < 0.85 * rmse_per_trial(linear, truth).mean()


def test_esn_validates_its_candidate_readouts_as_one_batch_exactly_as_one_by_one(problem):
    """The fit runs its grid of readouts (input scale x training noise x ridge) through the
    closed loop as one batch, and the training noises through the reservoir as one batch:
    every score, and the readout chosen, must be what each candidate gives alone."""
    data, batch, _ = problem
    esn = ESN(SYSTEM, {**ESN.default_config("smoke", SYSTEM), "n_train": 8, "n_val": 4})
    facts = esn.fit(data)
    c, norm = esn.config, data.normalisation
    u = norm.normalise_states(data.load("train", c["n_train"]).states)
    val = data.load("val", c["n_val"])
    mask, y_norm = observe_split(val.states, norm, seed=c["seed"])
    truth = norm.normalise_states(val.states)
    for scale in c["input_scale_grid"]:
        for noise in c["noise_grid"]:
            rng = np.random.default_rng([c["seed"], int(noise * 1e6)])
            driven = esn._teacher_forced(u + noise * rng.standard_normal(u.shape), scale)
            feats = esn._features(driven[:, c["washout"] :]).reshape(-1, esn._n_features())
            targets = u[:, c["washout"] + 1 :].reshape(-1, u.shape[-1])
            for beta in c["ridge_grid"]:
                gram = feats.T @ feats + beta * np.eye(feats.shape[1])
                w = scipy.linalg.solve(gram, feats.T @ targets, assume_a="pos").T
                (alone,) = esn._closed_loop(mask, np.nan_to_num(y_norm), w[None], np.array([scale]))
                label = f"input_scale={scale:g},noise={noise:g},ridge={beta:g}"
                np.testing.assert_allclose(
                    np.sqrt(np.mean((alone - truth) ** 2)), facts["val_rmse_norm"][label], rtol=1e-9
                )
    assert len(facts["val_rmse_norm"]) == len(c["input_scale_grid"]) * len(c["noise_grid"]) * len(
        c["ridge_grid"]
    )
    assert facts["val_rmse_norm"][
        f"input_scale={facts['input_scale']:g},noise={facts['train_noise']:g},ridge={facts['ridge']:g}"
    ] == min(facts["val_rmse_norm"].values())
    # a test batch: each trial's reconstruction does not depend on the other readouts in the batch
    observed = batch.mask[:, :, None] & np.isfinite(batch.y_norm)
    two = esn._closed_loop(
        observed,
        np.nan_to_num(batch.y_norm),
        np.stack([esn.w_out, 2 * esn.w_out]),
        np.array([esn.input_scale, 0.5]),
    )
    (one,) = esn._closed_loop(
        observed, np.nan_to_num(batch.y_norm), esn.w_out[None], np.array([esn.input_scale])
    )
    np.testing.assert_array_equal(two[0], one)


def test_csdi_sampling_settings_reuse_the_trained_network():
    """More samples or another stride must not retrain CSDI; a training setting must."""
    base = CSDI.configure("smoke", SYSTEM)
    identity = CSDI(SYSTEM, base).fit_identity()
    assert CSDI(SYSTEM, {**base, "n_samples": 9, "stride": 25}).fit_identity() == identity
    assert CSDI(SYSTEM, {**base, "epochs": base["epochs"] + 1}).fit_identity() != identity

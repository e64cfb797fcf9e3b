"""Science checks of PIDM-DP (pidm_bench/methods/pidm_dp) on the smoke profile.

The data are the first training/validation trajectories of Lorenz-63, regenerated from
their seeds (so no dataset build is needed), normalised by their own min/max; the
observations follow the paper's protocol obs10-noise05.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pidm_bench.core.interface import ObservationBatch, TrainingData
from pidm_bench.data.api import TrainingSet
from pidm_bench.data.batching import method_seed
from pidm_bench.data.cache import trajectories
from pidm_bench.data.generate import GeneratorSettings
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.protocols import get_protocol
from pidm_bench.data.splits import get_split
from pidm_bench.methods.common.torch_utils import count_parameters, torch_generator
from pidm_bench.methods.pidm_dp.config import PAPER_CODE, TRAINING_KEYS, sampler_settings
from pidm_bench.methods.pidm_dp.diffusion import Schedule, ddpm_step, predict_x0, strided_step, strided_steps
from pidm_bench.methods.pidm_dp.guidance import GuidanceLoss, physics_residual, safe_gradient
from pidm_bench.methods.pidm_dp.method import PIDMDP, DDPMPrior, PureAI
from pidm_bench.methods.pidm_dp.sampler import GuidedSampler, SamplerSettings
from pidm_bench.methods.pidm_dp.unet import UNet1D, halve
from pidm_bench.systems import get_system

# one worker runs this module: its module fixtures are built once (pytest-xdist loadgroup)
pytestmark = pytest.mark.xdist_group("pidm_dp")

SYSTEM = get_system("lorenz63")
N_TRAIN, N_VAL, N_TRIALS = 16, 8, 4


def _load(split: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    spec = get_split(split)
    trajs = trajectories(SYSTEM.name, spec, list(spec.indices)[:n], workers=1, progress=False)
    return np.stack([t.states for t in trajs]), np.stack([t.params for t in trajs])


@pytest.fixture(scope="module")
def data() -> TrainingData:
    states, params = _load("train", N_TRAIN)
    norm = Normalisation.fit(states, params)

    def loader(split: str, n: int | None) -> TrainingSet:
        s, p = _load(split, n or N_TRAIN)
        return TrainingSet(
            SYSTEM,
            split,
            s,
            p,
            GeneratorSettings().kept_times,
            np.array(["?"] * len(s)),
            norm,
            "test",
            "test",
        )

    return TrainingData(SYSTEM, norm, loader)


@pytest.fixture(scope="module")
def observed(data: TrainingData) -> tuple[ObservationBatch, np.ndarray]:
    """Observations of N_TRIALS validation trajectories and their truth."""
    states, _ = _load("val", N_TRIALS)
    proto = get_protocol("obs10-noise05")
    drawn = [proto.observe(s, data.normalisation, seed=100 + i) for i, s in enumerate(states)]
    batch = ObservationBatch(
        system=SYSTEM,
        times=GeneratorSettings().kept_times,
        mask=np.stack([d[0] for d in drawn]),
        y=np.stack([d[2] for d in drawn]),
        y_norm=np.stack([d[1] for d in drawn]),
        noise_std=proto.physical_noise_std(data.normalisation),
        noise_std_norm=proto.noise_std,
        normalisation=data.normalisation,
        seeds=np.array([method_seed(100 + i) for i in range(N_TRIALS)]),
    )
    return batch, states


@pytest.fixture(scope="module")
def trained(data: TrainingData) -> PIDMDP:
    method = PIDMDP(SYSTEM, PIDMDP.default_config("smoke", SYSTEM))
    facts = method.fit(data)
    assert np.isfinite(facts["best_val_loss"])
    return method


def _variant(cls: type[PIDMDP], trained: PIDMDP, **overrides) -> PIDMDP:
    method = cls(SYSTEM, {**cls.default_config("smoke", SYSTEM), **overrides})
    method.model = trained.model
    return method


def test_paper_network_has_about_2_9m_parameters():
    # The paper states ~2.9M; its code (concatenation skips) has 2.93M; additive skips (the text) 2.76M.
    concat = count_parameters(UNet1D(SYSTEM.state_dim + SYSTEM.param_dim, skip="concat"))
    additive = count_parameters(UNet1D(SYSTEM.state_dim + SYSTEM.param_dim, skip="add"))
    assert 2.85e6 < concat < 3.0e6
    assert 2.6e6 < additive < 3.0e6


def test_unet_keeps_the_shape_at_l_1000():
    net = UNet1D(6, widths=(8, 16, 16), time_dim=16, heads=2)
    out = net(torch.randn(2, 6, 1000), torch.tensor([0, 999]))
    assert out.shape == (2, 6, 1000)


@pytest.mark.parametrize("length", [1000, 125, 7])
def test_halving_is_avg_pool_bit_for_bit_values_and_gradients(length):
    # the shipped checkpoints and the official records were made with F.avg_pool1d
    x = torch.randn(4, 16, length, generator=torch.Generator().manual_seed(length), requires_grad=True)
    upstream = torch.randn(4, 16, length // 2, generator=torch.Generator().manual_seed(1))
    pooled = torch.nn.functional.avg_pool1d(x, 2)
    (expected,) = torch.autograd.grad(pooled, x, upstream)
    halved = halve(x)
    (got,) = torch.autograd.grad(halved, x, upstream)
    assert torch.equal(halved, pooled) and torch.equal(got, expected)


def test_physics_residual_of_truth_is_tiny_against_noise(data: TrainingData):
    states, params = _load("train", 2)
    true = physics_residual(torch.as_tensor(states), torch.as_tensor(params), SYSTEM, 0.05)
    noise = data.normalisation.denormalise_states(torch.randn(2, 1000, 3, dtype=torch.float64))
    noisy = physics_residual(noise, torch.as_tensor(params), SYSTEM, 0.05)
    assert torch.all(true < 1e-6 * noisy)


def test_reverse_step_modes_agree_without_clamping():
    # Text (eps mean) and code (posterior mean from x0-hat) are the same mean when x0-hat is unclamped.
    sched, x, eps = Schedule(), torch.randn(2, 4, 16), torch.randn(2, 4, 16)
    for t in (999, 500, 3):
        x0 = predict_x0(x, eps, sched.coefficient("abar", t), None)
        zero = torch.zeros_like(x)
        text = ddpm_step(sched, x, eps, x0, t, zero, "text")
        code = ddpm_step(sched, x, eps, x0, t, zero, "code")
        assert torch.allclose(text, code, atol=1e-4)


def test_strided_step_with_the_true_noise_recovers_x0():
    sched, x0 = Schedule(), torch.rand(2, 4, 16) * 2 - 1
    noise = torch.randn_like(x0)
    t = 700
    x_t = sched.q_sample(x0, torch.tensor([t, t]), noise)
    x0_hat = predict_x0(x_t, noise, sched.coefficient("abar", t), 3.0)
    out = strided_step(sched, x_t, x0_hat, t, -1, torch.zeros_like(x0), eta=1.0)
    assert torch.allclose(out, x0, atol=1e-4)
    assert strided_steps(1000, 40)[0] == 999 and strided_steps(1000, 40)[-1] == 0


def test_guidance_gradient_is_finite_and_clipped_per_trial(observed):
    batch, _ = observed
    loss = GuidanceLoss.from_observations(SYSTEM, batch.normalisation, batch.dt, batch.y_norm, batch.mask)
    x = (torch.randn(N_TRIALS, 6, 1000) * 0.5).requires_grad_(True)
    total, l_phy = loss.total(x, lam=2.0)
    (g,) = torch.autograd.grad(total.sum(), x)
    assert torch.isfinite(total).all() and torch.isfinite(l_phy).all() and torch.isfinite(g).all()
    g = g.clone()
    g[0] *= 1e6  # one trial's huge gradient must not shrink another's step
    safe = safe_gradient(g, 0.15)
    norms = safe.flatten(1).norm(dim=1)
    assert torch.all(norms <= 0.15 + 1e-6)
    small = safe_gradient(g[1:] * 1e-6, 0.15)
    assert torch.allclose(small, g[1:] * 1e-6, rtol=1e-4)  # below the threshold: unchanged


def test_guidance_lowers_the_data_misfit_against_the_prior(trained, observed):
    batch, truth = observed
    # without the 1e4 rule: the smoke network's early x0-hat breaks it at every step
    guided = _variant(PIDMDP, trained, phy_cutoff=None).reconstruct(batch)
    prior = _variant(DDPMPrior, trained).reconstruct(batch)
    misfit = [np.mean([d["data_rmse_norm"] for d in r.diagnostics]) for r in (guided, prior)]
    assert misfit[0] < 0.8 * misfit[1]
    assert guided.states.shape == truth.shape and np.all(np.isfinite(guided.states))
    assert guided.params.shape == (N_TRIALS, SYSTEM.param_dim)


def test_injected_nan_and_exception_fall_back_and_are_counted(trained, observed):
    batch, _ = observed

    def nan_in_trial_0(step: int, total: torch.Tensor) -> torch.Tensor:
        return (
            torch.where(torch.arange(len(total)) == 0, torch.full_like(total, float("nan")), total)
            if step == 2
            else total
        )

    def raise_at_step_3(step: int, total: torch.Tensor) -> torch.Tensor:
        if step == 3:
            raise FloatingPointError("injected")
        return total

    method = _variant(PIDMDP, trained)
    out = method.reconstruct(batch, hook=nan_in_trial_0)
    assert [d["guidance_skipped_nonfinite"] for d in out.diagnostics] == [1, 0, 0, 0]
    step_2_t = strided_steps(method.schedule.T, method.config["steps"])[2]
    assert [d["guidance_last_skip_t"] for d in out.diagnostics] == [step_2_t, -1, -1, -1]
    assert np.all(np.isfinite(out.states))
    out = method.reconstruct(batch, hook=raise_at_step_3)
    assert [d["guidance_fallbacks"] for d in out.diagnostics] == [1] * N_TRIALS
    assert np.all(np.isfinite(out.states))


def test_a_trial_does_not_depend_on_its_batch(observed):
    # In float64, so that only a real coupling (not the batch-size dependent rounding of the
    # convolutions, which the sampler amplifies) could make the two runs differ.
    batch, _ = observed
    torch.manual_seed(0)
    net = UNet1D(6, widths=(8, 16, 16), time_dim=16, heads=2).double().requires_grad_(False)
    sampler = GuidedSampler(net, Schedule(), SamplerSettings(kind="strided", steps=6, lambda_base=2.0))
    runs = []
    for idx in ([0, 1], [1]):
        loss = GuidanceLoss.from_observations(
            SYSTEM, batch.normalisation, batch.dt, batch.y_norm[idx], batch.mask[idx], dtype=torch.float64
        )
        runs.append(sampler.sample((6, 1000), [torch_generator(s) for s in batch.seeds[idx]], loss).x0)
    torch.testing.assert_close(runs[0][1], runs[1][0], rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize(("mse", "fires"), [(5e4, True), (5e3, False)])
def test_the_physics_cutoff_compares_the_mse_not_its_log(observed, mse, fires):
    # L_phy = log(1 + MSE) stays below 89 in float32: a cutoff on L_phy itself never fired
    batch, _ = observed

    class ConstantResidual(GuidanceLoss):
        def physics(self, x0_hat: torch.Tensor) -> torch.Tensor:
            return torch.full((len(x0_hat),), float(np.log1p(mse)), dtype=x0_hat.dtype) + 0 * x0_hat.sum()

    torch.manual_seed(0)
    net = UNet1D(6, widths=(8, 16, 16), time_dim=16, heads=2).requires_grad_(False)
    settings = SamplerSettings(kind="strided", steps=6, lambda_base=2.0, phy_cutoff=1e4)
    loss = ConstantResidual.from_observations(SYSTEM, batch.normalisation, batch.dt, batch.y_norm, batch.mask)
    out = GuidedSampler(net, Schedule(), settings).sample(
        (6, 1000), [torch_generator(s) for s in batch.seeds], loss
    )
    expected = 6 if fires else 0  # lambda(t) = lambda_base (1 - t/T) > 0 at each of the 6 steps
    assert out.counts["guidance_phy_cutoff"].tolist() == [expected] * N_TRIALS


def test_variants_share_one_network_and_lambda_base_overrides():
    ids = {
        cls.name: cls(SYSTEM, cls.default_config("cpu", SYSTEM)).fit_identity()
        for cls in (PIDMDP, PureAI, DDPMPrior)
    }
    assert ids["pidm-dp"] == ids["pure-ai"] == ids["ddpm-prior"]
    assert set(ids["pidm-dp"]["config"]) == set(TRAINING_KEYS)
    assert PureAI.default_config("cpu", SYSTEM)["lambda_base"] == 0.0
    config = PIDMDP.default_config("cpu", SYSTEM)
    assert sampler_settings(config, SYSTEM).lambda_base == SYSTEM.lambda_base
    assert sampler_settings({**config, "lambda_base": 5.0}, SYSTEM).lambda_base == 5.0
    assert not sampler_settings(DDPMPrior.default_config("cpu", SYSTEM), SYSTEM, DDPMPrior.guided).guided


def test_the_paper_code_switches_run(trained, observed):
    batch, _ = observed
    config = {**PIDMDP.default_config("smoke", SYSTEM), **PAPER_CODE, "skip": "add"}
    out = _variant(PIDMDP, trained, **config).reconstruct(batch)
    assert np.all(np.isfinite(out.states))
    assert len(out.diagnostics[0]["params_pooled_mean"]) == SYSTEM.param_dim


@pytest.mark.parametrize("profile", ["cpu", "paper"])
def test_the_first_width_covers_every_channel(profile):
    """The output 1x1 convolution reads widths[0] features per time index, so a narrower
    first stage caps the rank of eps_theta below the channel count (Lorenz-96's 21
    channels through 16 features could not be denoised)."""
    from pidm_bench.systems import SYSTEM_NAMES

    for name in SYSTEM_NAMES:
        system = get_system(name)
        widths = PIDMDP.default_config(profile, system)["widths"]
        assert widths[0] >= system.state_dim + system.param_dim, name


def test_a_quiet_run_silences_the_samplers_own_progress_bar(capfd, tmp_path, monkeypatch):
    """The cpu profile's sampler shows a bar; a run under --quiet hands the method
    progress=False and the bar is gone, without changing the configuration's identity."""
    from pidm_bench.data.api import load_test_set
    from pidm_bench.data.batching import make_batch
    from pidm_bench.isolation.session import LoadRequest, MethodSession

    monkeypatch.setenv("PIDM_BENCH_CACHE", str(tmp_path / "cache"))  # the shipped checkpoint loads
    batch = make_batch(load_test_set("lorenz63", "id"), [0], oracle=False)
    configs = []
    for progress in (True, False):
        session = MethodSession(LoadRequest("pidm-dp", "cpu", "lorenz63", {"steps": 3}, progress=progress))
        assert session.fit(progress=False)["cached"] is True
        capfd.readouterr()
        session.reconstruct(batch)
        assert ("sample:" in capfd.readouterr().err) is progress
        configs.append(session.describe().config)
    assert configs[0] == configs[1]

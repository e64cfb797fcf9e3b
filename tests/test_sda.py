"""SDA (``pidm_bench.methods.sda``): the local score composes its windows exactly as the
reference folds them; with the exact score of a Gaussian prior, the predictor samples the
prior, the Langevin corrector keeps it, and the likelihood score pulls observed entries
toward their observations (and only those); the trained method reads no truth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pidm_bench.methods.sda.network import LocalScore
from pidm_bench.methods.sda.posterior import CosineVP, GaussianObservations, denoising_loss, sample_posterior

SCHEDULE = CosineVP(1e-3)


class ExactGaussianScore(torch.nn.Module):
    """eps(x, t) = E[eps | x(t)] for a standard normal prior, entry by entry: x(t) is
    N(0, mu^2 + sigma^2), so eps = sigma x / (mu^2 + sigma^2)."""

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        mu, sigma = SCHEDULE.mu(t), SCHEDULE.sigma(t)
        return sigma * x / (mu**2 + sigma**2)


def _sample(values, mask, std, gamma, steps=128, corrections=0, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = GaussianObservations(values=values * mask, mask=mask, std=torch.tensor([std]), gamma=gamma)
    return sample_posterior(
        ExactGaussianScore(),
        SCHEDULE,
        obs,
        lambda: torch.randn(values.shape, generator=g),
        steps,
        corrections,
        0.25,
    )


def test_schedule_ends_are_the_clean_data_and_the_reference_noise():
    assert float(SCHEDULE.mu(torch.tensor(0.0))) == pytest.approx(1.0)
    assert float(SCHEDULE.sigma(torch.tensor(0.0))) == pytest.approx(1e-3)
    # at t = 1 the signal is eta: x(1) is noise with a 1e-3 trace of the data
    assert float(SCHEDULE.mu(torch.tensor(1.0))) == pytest.approx(1e-3, rel=1e-4)
    assert float(SCHEDULE.sigma(torch.tensor(1.0))) == pytest.approx(1.0, abs=1e-5)


def test_local_score_takes_each_state_from_the_window_it_centres():
    """The composed eps equals the kernel run window by window: state i from window i - k
    (its centre), the first k from window 0 and the last k from the last window."""
    torch.manual_seed(0)
    order, d, length = 2, 3, 11
    score = LocalScore(d, order, embedding=8, width=16, depth=2)
    x, t = torch.randn(2, length, d), torch.tensor(0.4)
    composed = score(x, t)
    windows = [x[:, i : i + 2 * order + 1] for i in range(length - 2 * order)]
    by_window = [score.window_noise(w, t.expand(2)) for w in windows]
    expected = torch.cat(
        [
            by_window[0][:, :order],
            torch.stack([w[:, order] for w in by_window], dim=1),
            by_window[-1][:, order + 1 :],
        ],
        dim=1,
    )
    torch.testing.assert_close(composed, expected, rtol=1e-5, atol=1e-6)
    # locality: a state's eps does not move when a state more than k away does
    moved = x.clone()
    moved[:, 8] += 5.0
    torch.testing.assert_close(score(moved, t)[:, : 8 - order], composed[:, : 8 - order])
    assert not torch.allclose(score(moved, t)[:, 8], composed[:, 8])


def test_predictor_with_the_exact_score_samples_the_prior():
    values = torch.zeros(400, 50, 1)
    x = _sample(values, torch.zeros_like(values), std=0.5, gamma=3e-2)
    # 20000 independent draws: a standard error of 0.007 on the mean, 0.005 on the std
    assert float(x.mean()) == pytest.approx(0.0, abs=0.03)
    assert float(x.std()) == pytest.approx(1.0, abs=0.02)


def test_langevin_corrections_keep_the_prior():
    """One corrector step of amplitude tau per step: unadjusted Langevin at a step of tau
    times the variance, whose stationary std is 1 / sqrt(1 - tau / 2) = 1.07 at tau 0.25."""
    values = torch.zeros(200, 100, 1)
    x = _sample(values, torch.zeros_like(values), std=0.5, gamma=3e-2, corrections=1)
    assert float(x.mean()) == pytest.approx(0.0, abs=0.02)
    assert 1.0 < float(x.std()) < 1.1


def test_likelihood_pulls_observed_entries_toward_their_observations_only():
    """Observed entries end between the prior mean (0) and the observation, nearer the
    observation the smaller its noise, and narrower than the prior; unobserved entries of
    this independent prior stay standard normal."""
    length = 100
    y = torch.full((300, length, 1), 1.5)
    mask = torch.zeros_like(y)
    mask[:, ::10] = 1.0
    means = {}
    for std in (0.5, 0.1):
        x = _sample(y, mask, std=std, gamma=3e-2)
        observed, free = x[mask.bool()], x[~mask.bool()]
        means[std] = float(observed.mean())
        assert 0.0 < means[std] < 1.5 + 3 * std
        assert float(observed.std()) < 0.5
        assert float(free.mean()) == pytest.approx(0.0, abs=0.02)
        assert float(free.std()) == pytest.approx(1.0, abs=0.03)
    assert abs(means[0.1] - 1.5) < abs(means[0.5] - 1.5)
    assert means[0.1] == pytest.approx(1.5 / (1 + 0.1**2), abs=0.05)


def test_denoising_loss_is_lowest_for_the_true_noise_predictor():
    """On standard normal windows the exact eps scores below a network that predicts 0."""
    g = torch.Generator().manual_seed(0)
    windows = torch.randn(4096, 5, 3, generator=g)

    class Exact(torch.nn.Module):
        def window_noise(self, x, t):
            return ExactGaussianScore()(x, t[:, None, None])

    class Zero(torch.nn.Module):
        def window_noise(self, x, t):
            return torch.zeros_like(x)

    exact = float(denoising_loss(Exact(), SCHEDULE, windows, torch.Generator().manual_seed(1)))
    zero = float(denoising_loss(Zero(), SCHEDULE, windows, torch.Generator().manual_seed(1)))
    assert zero == pytest.approx(1.0, abs=0.02)  # E[eps^2]
    # the exact predictor's error is E[mu^2 / (mu^2 + sigma^2)] over t, about 0.5 here
    assert exact < 0.6 * zero
    np.testing.assert_array_less(exact, zero)

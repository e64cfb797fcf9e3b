"""Scoring one trial, per system: every metric of ``score_trial`` (RMSE variants, the
reconstruction's Rosenstein MLE, MAPE) for a noisy reconstruction of a synthetic
trajectory; the truth's MLE is computed once beforehand, as the harness caches it."""

from __future__ import annotations

import numpy as np
import pytest

from pidm_bench.science.lyapunov import max_lyapunov
from pidm_bench.science.scoring import score_trial
from pidm_bench.systems import SYSTEM_NAMES


@pytest.mark.benchmark(group="scoring")
@pytest.mark.parametrize("system_name", SYSTEM_NAMES)
def test_score_trial(benchmark, problem, system_name: str) -> None:
    p = problem(system_name)
    x = p.states[p.test][0]
    batch = p.batch(1)
    x_hat = x + np.random.default_rng(0).normal(0.0, 0.05, x.shape) * p.normalisation.state_scale
    kwargs = {
        "system": p.system,
        "x_hat": x_hat,
        "x": x,
        "mask": batch.mask[0],
        "dt": batch.dt,
        "p_hat": p.system.midpoint_params(),
        "p": p.params[p.test][0],
        "scale": p.normalisation.state_scale,
        "mle_truth": max_lyapunov(x, batch.dt, p.system.lyapunov),
    }
    status, metrics = benchmark(lambda: score_trial(**kwargs))
    assert np.isfinite(metrics["rmse"])

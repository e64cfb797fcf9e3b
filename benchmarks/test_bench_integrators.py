"""One Dormand-Prince 5 step of a whole batch, per system: 16 trajectories x 999 time
indices at once, as PIDM-DP's physics guidance takes it (``physics_residual``), in numpy
(float64) and in torch (float32, the sampler's dtype). Accuracy against scipy is
``benchmarks/integrator_accuracy.py``."""

from __future__ import annotations

import numpy as np
import pytest

from pidm_bench.science.integrators import dp5_step
from pidm_bench.systems import SYSTEM_NAMES

BATCH = 16


@pytest.mark.benchmark(group="dp5-step")
@pytest.mark.parametrize("backend", ["numpy", "torch"])
@pytest.mark.parametrize("system_name", SYSTEM_NAMES)
def test_dp5_step(benchmark, report, problem, system_name: str, backend: str) -> None:
    p = problem(system_name)
    states = p.states[p.test][:BATCH, :-1]  # (B, L - 1, D): every step but the last
    params = p.params[p.test][:BATCH, None, :]  # (B, 1, P), broadcast over time
    if backend == "torch":
        import torch

        states, params = (
            torch.as_tensor(states, dtype=torch.float32),
            torch.as_tensor(params, dtype=torch.float32),
        )
    field = p.system.vector_field
    with np.errstate(all="ignore"):
        out = benchmark(dp5_step, field, states, params, 0.05)
    assert tuple(out.shape) == tuple(states.shape)
    report.per(BATCH * states.shape[1], "state")

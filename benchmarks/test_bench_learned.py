"""Reconstruction of one batch by the learned baselines (CSDI, GRU-ODE-Bayes, the echo state
network) at the ``smoke`` profile, each trained once per session on the synthetic Lorenz-63
trajectories (the smoke networks: training them at the cpu profile would take minutes)."""

from __future__ import annotations

import pytest

from pidm_bench.methods.csdi import CSDI
from pidm_bench.methods.esn import ESN
from pidm_bench.methods.gru_ode import GRUODE

SYSTEM = "lorenz63"
TRIALS = 4
ROUNDS = {"csdi": 3, "gru-ode": 5, "esn": 10}  # CSDI samples 3 x 20 steps per window


@pytest.fixture(scope="session")
def fitted(problem):
    """``fitted(cls)``: the method at the smoke profile, fitted once per session."""
    made = {}

    def get(cls):
        if cls not in made:
            p = problem(SYSTEM)
            method = cls(p.system, cls.default_config("smoke", p.system))
            method.progress = False
            method.fit(p.training_data())
            made[cls] = method
        return made[cls]

    return get


@pytest.mark.benchmark(group="learned")
@pytest.mark.parametrize("cls", [CSDI, GRUODE, ESN], ids=lambda c: c.name)
def test_learned_reconstruct(pedantic, report, problem, fitted, cls) -> None:
    method = fitted(cls)
    batch = problem(SYSTEM).batch(TRIALS)
    out = pedantic(lambda: method.reconstruct(batch), rounds=ROUNDS[cls.name], warmup_rounds=1)
    assert out.states.shape[0] == TRIALS
    report.per(TRIALS, "trajectory")

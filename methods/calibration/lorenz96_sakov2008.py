"""Lorenz-96 with 40 variables of Sakov and Oke (2008, table 1), DAPPER's
``mods/Lorenz96/sakov2008.py``: F = 8, dt 0.05, every variable observed every step with
R = I, X0 ~ N(e_1, 0.001 I), burn-in 20 time units. Score: rmse.a of the filter.

Full runs: 2000 steps, 2 seeds (DAPPER runs 1000 steps, one seed). Quick: 700 steps, 1 seed.
"""

from __future__ import annotations

from pidm_bench.core.calibration import CalibrationCase
from pidm_bench.methods.ensemble.twin import run_twin, sakov2008_lorenz96

SOURCE = "DAPPER mods/Lorenz96/sakov2008.py (Sakov and Oke 2008, table 1)"
EXPERIMENT = "Lorenz-96 (40), Sakov 2008: dt 0.05, obs every step, R = I"


def enkf_n40(quick: bool) -> float:
    """The stochastic EnKF, N = 40, inflation 1.06 (DAPPER's PertObs tuning)."""
    steps, seeds = (700, [0]) if quick else (2000, [0, 1])
    return run_twin(sakov2008_lorenz96(steps), n_members=40, inflation=1.06, seeds=seeds).analysis


def denkf_n40(quick: bool) -> float:
    """The deterministic EnKF (DEnKF), N = 40, inflation 1.01 (DAPPER's DEnKF tuning)."""
    steps, seeds = (700, [0]) if quick else (2000, [0, 1])
    return run_twin(
        sakov2008_lorenz96(steps), n_members=40, inflation=1.01, seeds=seeds, deterministic=True
    ).analysis


CASES = (
    CalibrationCase(
        name="sakov2008-l96/enkf-n40",
        experiment=EXPERIMENT,
        method="EnKF, perturbed obs, N = 40, infl 1.06",
        metric="rmse.a",
        published=0.22,
        source=SOURCE + ", EnKF('PertObs', N=40, infl=1.06)",
        band=(0.20, 0.24),
        quick_band=(0.18, 0.27),
        run=enkf_n40,
    ),
    CalibrationCase(
        name="sakov2008-l96/denkf-n40",
        experiment=EXPERIMENT,
        method="DEnKF, N = 40, infl 1.01",
        metric="rmse.a",
        published=0.18,
        source=SOURCE + ", EnKF('DEnKF', N=40, infl=1.01)",
        band=(0.16, 0.20),
        quick_band=(0.14, 0.23),
        run=denkf_n40,
    ),
)

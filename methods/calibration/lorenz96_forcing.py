"""The Lorenz-96 forcing estimated with the state, Bocquet and Sakov (2013), section 3.3,
as DAPPER's ``docs/examples/param_estim.py`` reproduces it: 40 variables, truth F = 8,
dt 0.05, only the state observed (every variable, every step, R = I), states of the truth
and the ensemble ~ N(0, 0.01 I), the forcing appended to the state with the first guess
N(7, 0.1^2), burn-in 5 time units. DAPPER stores no expected value: the case passes when
the forcing converges near 8 (its time-mean RMS error after burn-in, rmse.param.a, under
0.1, a tenth of the first guess's error).

Full runs: 1000 steps (DAPPER's), 2 seeds. Quick: 300 steps, 1 seed.
"""

from __future__ import annotations

from pidm_bench.core.calibration import CalibrationCase
from pidm_bench.methods.ensemble.ienks import SmootherSettings
from pidm_bench.methods.ensemble.twin import forcing_lorenz96, run_augmented_twin


def ienks_forcing(quick: bool) -> float:
    """The augmented iEnKS, N = 20, lag 4, shift 1, at most 10 iterations, inflation 1.02;
    returns rmse.param.a."""
    steps, seeds = (300, [0]) if quick else (1000, [0, 1])
    settings = SmootherSettings(lag=4, shift=1, iterations=10, tolerance=1e-5, inflation=1.02)
    scores = run_augmented_twin(
        forcing_lorenz96(steps),
        n_members=20,
        settings=settings,
        seeds=seeds,
        param_mean=(7.0,),
        param_var=0.01,
    )
    return scores.param_rmse


CASES = (
    CalibrationCase(
        name="bocquet-sakov2013-l96/forcing",
        experiment="Lorenz-96 (40) forcing estimation: truth F = 8, first guess 7",
        method="augmented iEnKS, N = 20, lag 4, infl 1.02",
        metric="rmse.param.a",
        published=None,
        source="Bocquet and Sakov 2013, section 3.3; DAPPER docs/examples/param_estim.py (no stored value)",
        band=(0.0, 0.1),
        run=ienks_forcing,
        note="no published figure: passes when the forcing converges near 8",
    ),
)

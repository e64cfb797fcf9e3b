"""Lorenz-96 (40 variables) observed every 0.2 time units, Bocquet and Sakov (2013,
"Joint state and parameter estimation with an iterative ensemble Kalman smoother", NPG,
fig. 4), as DAPPER's ``mods/Lorenz96/sakov2008.py`` sets it: dt 0.05 (4 RK4 steps per
cycle), every variable observed with R = I, X0 ~ N(e_1, 0.001 I), burn-in 20 time units.
Scores: the iEnKS's and cycled strong-constraint 4D-Var's rmse.a (the analysis at each
window's end), 4D-Var at lags 1, 2, 4 with DAPPER's background scalings of B = I.

Full runs: 1000 cycles (DAPPER's), 2 seeds. Quick: 250 cycles, 1 seed.
"""

from __future__ import annotations

from pidm_bench.core.calibration import CalibrationCase
from pidm_bench.methods.ensemble.ienks import SmootherSettings
from pidm_bench.methods.ensemble.twin import bocquet_sakov2013_lorenz96, run_ienks_twin
from pidm_bench.methods.variational.twin import var4d_twin

SOURCE = "DAPPER mods/Lorenz96/sakov2008.py (Bocquet and Sakov 2013, fig. 4)"
EXPERIMENT = "Lorenz-96 (40), Bocquet-Sakov 2013: obs every 0.2, R = I"


def ienks_lag4(quick: bool) -> float:
    """The iEnKS, N = 20, lag 4 cycles, shift 1, at most 10 iterations, inflation 1.02."""
    cycles, seeds = (250, [0]) if quick else (1000, [0, 1])
    settings = SmootherSettings(lag=4, shift=1, iterations=10, tolerance=1e-5, inflation=1.02)
    return run_ienks_twin(
        bocquet_sakov2013_lorenz96(cycles), n_members=20, settings=settings, seeds=seeds
    ).analysis


def _var4d(lag: int, xb: float):
    def run(quick: bool) -> float:
        cycles, seeds = (250, [0]) if quick else (1000, [0, 1])
        return var4d_twin(bocquet_sakov2013_lorenz96(cycles), lag=lag, xb=xb, seeds=seeds)

    run.__doc__ = f"Cycled strong-constraint 4D-Var, lag {lag} cycles, B = {xb:g} I."
    return run


# DAPPER's Var4D lines of the same file: (lag, xB, published rmse.a)
VAR4D = ((1, 0.2, 0.46), (2, 0.1, 0.39), (4, 0.02, 0.37))
VAR4D_NOTE = (
    "B = xB I, as DAPPER's Var4D had it when these scores were made (its default B became the "
    "truth's climatology in 2019, about 13 I here, with which the published xB score 0.66 / 0.59 / 0.49)"
)

CASES = (
    CalibrationCase(
        name="bocquet-sakov2013-l96/ienks-lag4",
        experiment=EXPERIMENT,
        method="iEnKS, N = 20, lag 4, infl 1.02",
        metric="rmse.a",
        published=0.31,
        source=SOURCE + ", iEnKS('Sqrt', N=20, Lag=4, xN=2)",
        band=(0.25, 0.35),
        quick_band=(0.23, 0.38),
        run=ienks_lag4,
        note=(
            "DAPPER inflates adaptively (EnKF-N, xN = 2); ours uses a fixed 1.02, which "
            "scores a little lower, hence the band's wider lower side"
        ),
    ),
    *(
        CalibrationCase(
            name=f"bocquet-sakov2013-l96/4dvar-lag{lag}",
            experiment=EXPERIMENT,
            method=f"strong-constraint 4D-Var, lag {lag}, xB {xb:g}",
            metric="rmse.a",
            published=published,
            source=SOURCE + f", Var4D(Lag={lag}, xB={xb:g})",
            band=(round(published * 0.88, 3), round(published * 1.12, 3)),
            run=_var4d(lag, xb),
            note=VAR4D_NOTE,
        )
        for lag, xb, published in VAR4D
    ),
)

"""Lorenz-63 of Sakov, Oliver and Bertino (2012, MWR, table 1), DAPPER's
``mods/Lorenz63/sakov2012.py``: dt 0.01, all three variables observed every 25 steps with
R = 2I, X0 ~ N([1.509, -1.531, 25.46], 2I), 1000 cycles, burn-in 16 time units. Scores
are rmse.a: the analysis mean's spatial RMS error at the observation times after burn-in
(for the iEnKS, the analysis at each window's end), averaged over cycles and seeds.

Full runs: DAPPER's 1000 cycles, 4 seeds (DAPPER's figures come from one run of that
length, so they carry a few hundredths of sampling noise; the bands allow about 10%).
Quick runs: 300 cycles, 2 seeds, wider bands.
"""

from __future__ import annotations

from pidm_bench.core.calibration import CalibrationCase
from pidm_bench.methods.ensemble.ienks import SmootherSettings
from pidm_bench.methods.ensemble.twin import run_ienks_twin, run_twin, sakov2012_lorenz63

SOURCE = "DAPPER mods/Lorenz63/sakov2012.py (Sakov et al. 2012, table 1)"
EXPERIMENT = "Lorenz-63, Sakov 2012: dt 0.01, obs every 25 steps, R = 2I"


def _length(quick: bool) -> tuple[int, list[int]]:
    return (300, [0, 1]) if quick else (1000, [0, 1, 2, 3])


def enkf_n10(quick: bool) -> float:
    """The stochastic EnKF, N = 10, inflation 1.04 (DAPPER's PertObs tuning)."""
    cycles, seeds = _length(quick)
    return run_twin(sakov2012_lorenz63(cycles), n_members=10, inflation=1.04, seeds=seeds).analysis


def ienks_n10(quick: bool) -> float:
    """The iEnKS, N = 10, lag 1 cycle, shift 1, at most 10 iterations, inflation 1.02
    (DAPPER's iEnKS('Sqrt', N=10, infl=1.02, rot=True): Lag 1 and nIter 10 are its
    defaults)."""
    cycles, seeds = _length(quick)
    settings = SmootherSettings(lag=1, shift=1, iterations=10, tolerance=1e-5, inflation=1.02, rotate=True)
    return run_ienks_twin(sakov2012_lorenz63(cycles), n_members=10, settings=settings, seeds=seeds).analysis


CASES = (
    CalibrationCase(
        name="sakov2012-l63/enkf-n10",
        experiment=EXPERIMENT,
        method="EnKF, perturbed obs, N = 10, infl 1.04",
        metric="rmse.a",
        published=0.65,
        source=SOURCE + ", EnKF('PertObs', N=10, infl=1.04)",
        band=(0.58, 0.72),
        quick_band=(0.52, 0.80),
        run=enkf_n10,
        note=(
            "ours is the perturbed-observation EnKF, so it is held to DAPPER's PertObs line "
            "(0.65); the 0.60 of the same table is the square-root EnKF with a random "
            "rotation (infl 1.02), which the stochastic filter's sampling noise keeps above"
        ),
    ),
    CalibrationCase(
        name="sakov2012-l63/ienks-n10",
        experiment=EXPERIMENT,
        method="iEnKS, N = 10, lag 1, infl 1.02, rotation",
        metric="rmse.a",
        published=0.31,
        source=SOURCE + ", iEnKS('Sqrt', N=10, infl=1.02, rot=True)",
        band=(0.27, 0.35),
        quick_band=(0.24, 0.40),
        run=ienks_n10,
    ),
)

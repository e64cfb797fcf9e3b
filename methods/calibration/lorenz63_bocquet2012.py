"""Lorenz-63 of Bocquet and Sakov (2012, NPG, fig. 11), DAPPER's
``mods/Lorenz63/bocquet2012.py``: Sakov 2012's setup (``lorenz63_sakov2012``) with R = I,
observed every 25 steps. Score: the iEnKS's rmse.a (the analysis at each window's end)."""

from __future__ import annotations

from pidm_bench.core.calibration import CalibrationCase
from pidm_bench.methods.calibration.lorenz63_sakov2012 import _length
from pidm_bench.methods.ensemble.ienks import SmootherSettings
from pidm_bench.methods.ensemble.twin import bocquet2012_lorenz63, run_ienks_twin


def ienks_n10(quick: bool) -> float:
    """The iEnKS, N = 10, lag 1, shift 1, at most 10 iterations, inflation 1.02."""
    cycles, seeds = _length(quick)
    settings = SmootherSettings(lag=1, shift=1, iterations=10, tolerance=1e-5, inflation=1.02, rotate=True)
    return run_ienks_twin(bocquet2012_lorenz63(cycles), n_members=10, settings=settings, seeds=seeds).analysis


CASES = (
    CalibrationCase(
        name="bocquet2012-l63/ienks-n10",
        experiment="Lorenz-63, Bocquet 2012: dt 0.01, obs every 25 steps, R = I",
        method="iEnKS, N = 10, lag 1, infl 1.02, rotation",
        metric="rmse.a",
        published=0.22,
        source="DAPPER mods/Lorenz63/bocquet2012.py, iEnKS('Sqrt', N=10, infl=1.02, rot=True)",
        band=(0.19, 0.25),
        quick_band=(0.16, 0.28),
        run=ienks_n10,
    ),
)

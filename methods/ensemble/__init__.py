"""Ensemble data assimilation in numpy, batched over trials and members: the stochastic
(perturbed-observation) and deterministic (DEnKF) EnKF analyses, the cycling filter with
divergence handling, the ensemble Rauch-Tung-Striebel smoother and the climatological
prior. ``methods.enkf`` wraps them as benchmark methods; the twin-experiment tests run them
directly."""

from pidm_bench.methods.ensemble.analysis import deterministic_analysis, perturbed_obs_analysis
from pidm_bench.methods.ensemble.climatology import Climatology
from pidm_bench.methods.ensemble.filter import FilterResult, FilterSettings, run_filter
from pidm_bench.methods.ensemble.smoother import rts_gain, rts_smooth, rts_smooth_members

__all__ = [
    "Climatology",
    "FilterResult",
    "FilterSettings",
    "deterministic_analysis",
    "perturbed_obs_analysis",
    "rts_gain",
    "rts_smooth",
    "rts_smooth_members",
    "run_filter",
]

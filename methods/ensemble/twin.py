"""Standard twin experiments for validating the filter and smoother against published
scores (DAPPER's conventions, docs: shared/reference/enkf_reference_scores.md): a truth run
of the model, observations of every component with R = obs_var I every ``obs_every``
stored steps (none at t = 0), an initial ensemble and truth both drawn from
N(x0_mean, x0_var I), no model error. Scores are time means, after burn-in, of the
per-step spatial RMS error of the ensemble mean."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pidm_bench.methods.ensemble.filter import FilterSettings, run_filter
from pidm_bench.methods.ensemble.smoother import rts_smooth
from pidm_bench.science.integrators import rk4_integrate
from pidm_bench.systems.base import VectorField


@dataclass(frozen=True)
class TwinSetup:
    """The model (``field`` with parameters ``params``), stored steps of ``step`` time
    units made of ``substeps`` RK4 steps, ``n_steps`` stored steps, observations every
    ``obs_every`` stored steps with variance ``obs_var``, prior N(x0_mean, x0_var I), and
    ``burn_in`` stored steps left out of the scores."""

    field: VectorField
    params: tuple[float, ...]
    x0_mean: tuple[float, ...]
    x0_var: float
    step: float
    substeps: int
    n_steps: int
    obs_every: int
    obs_var: float
    burn_in: int


@dataclass(frozen=True)
class TwinScores:
    """Mean over seeds of the time-mean spatial RMS error: of the filter analysis at
    observed steps, of the filter mean at every step, of the smoothed mean at every step
    (NaN without smoother); ``per_seed_analysis`` (S,); ``lost`` trials."""

    analysis: float
    filter_all: float
    smoother_all: float
    per_seed_analysis: np.ndarray
    lost: int


def sakov2012_lorenz63(cycles: int) -> TwinSetup:
    """Lorenz-63 of Sakov, Oliver and Bertino (2012, MWR) Table 1: dt 0.01, dko 25, R = 2I,
    X0 ~ N([1.509, -1.531, 25.46], 2I), burn-in 16 time units (64 cycles)."""
    from pidm_bench.systems.lorenz63 import vector_field

    return TwinSetup(
        vector_field,
        (10.0, 28.0, 8.0 / 3.0),
        (1.509, -1.531, 25.46),
        2.0,
        step=0.25,
        substeps=25,
        n_steps=cycles + 1,
        obs_every=1,
        obs_var=2.0,
        burn_in=64,
    )


def lorenz63_smoother_check(cycles: int) -> TwinSetup:
    """The smoother setting of enkf_reference_scores.md: dt 0.01, dko 10, R = 2I, every
    model step stored and scored."""
    base = sakov2012_lorenz63(cycles)
    return TwinSetup(
        base.field,
        base.params,
        base.x0_mean,
        base.x0_var,
        step=0.01,
        substeps=1,
        n_steps=cycles * 10 + 1,
        obs_every=10,
        obs_var=2.0,
        burn_in=1600,
    )


def run_twin(
    setup: TwinSetup,
    n_members: int,
    inflation: float,
    seeds: list[int],
    smoother: bool = False,
    damping: float = 1.0,
) -> TwinScores:
    """Run one truth, one observation record and one filter (plus smoother) per seed, all
    seeds as one batch."""
    rngs = [np.random.default_rng(s) for s in seeds]
    n_trials, dim = len(seeds), len(setup.x0_mean)
    params = np.asarray(setup.params)
    truth = np.empty((n_trials, setup.n_steps, dim))
    truth[:, 0] = setup.x0_mean + np.sqrt(setup.x0_var) * np.stack([r.standard_normal(dim) for r in rngs])
    for k in range(1, setup.n_steps):
        truth[:, k] = rk4_integrate(setup.field, truth[:, k - 1], params, setup.step, setup.substeps)
    mask = np.zeros((n_trials, setup.n_steps), dtype=bool)
    mask[:, setup.obs_every :: setup.obs_every] = True
    noise = np.stack([r.standard_normal(truth.shape[1:]) for r in rngs])
    y = np.where(mask[..., None], truth + np.sqrt(setup.obs_var) * noise, np.nan)
    initial = setup.x0_mean + np.sqrt(setup.x0_var) * np.stack(
        [r.standard_normal((n_members, dim)) for r in rngs]
    )

    def forecast(ensemble: np.ndarray) -> np.ndarray:
        return rk4_integrate(setup.field, ensemble, params, setup.step, setup.substeps)

    result = run_filter(
        initial,
        forecast,
        y,
        mask,
        np.full(dim, np.sqrt(setup.obs_var)),
        rngs,
        FilterSettings(inflation=inflation, keep_gains=smoother),
    )
    scored = slice(setup.burn_in, None)

    def spatial_rms(estimate: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean((estimate - truth) ** 2, axis=-1))[:, scored]

    per_step = spatial_rms(result.mean_a)
    per_seed_analysis = np.array([row[m].mean() for row, m in zip(per_step, mask[:, scored], strict=True)])
    smoothed = np.nan
    if smoother:
        smoothed = float(spatial_rms(rts_smooth(result.mean_a, result.mean_f, result.gains, damping)).mean())
    return TwinScores(
        float(per_seed_analysis.mean()),
        float(per_step.mean()),
        smoothed,
        per_seed_analysis,
        int(np.sum(result.lost_at >= 0)),
    )

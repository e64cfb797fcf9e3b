"""Standard twin experiments for validating the filters and smoothers against published
scores (DAPPER's conventions, docs: shared/reference/enkf_reference_scores.md; the setups
``pidm-bench calibrate`` runs, ``methods/calibration/``): a truth run
of the model, observations of every component with R = obs_var I every ``obs_every``
stored steps (none at t = 0), an initial ensemble and truth both drawn from
N(x0_mean, x0_var I), no model error. Scores are time means, after burn-in, of the
per-step spatial RMS error of the ensemble mean."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pidm_bench.methods.ensemble.filter import FilterSettings, run_filter
from pidm_bench.methods.ensemble.ienks import SmootherResult, SmootherSettings, run_smoother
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


def lorenz96_ring(x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The Lorenz-96 vector field on a ring of any size (the literature's 40 variables;
    ``pidm_bench.systems.lorenz96`` fixes the benchmark's 20); ``p = (F,)``."""
    return (np.roll(x, -1, axis=-1) - np.roll(x, 2, axis=-1)) * np.roll(x, 1, axis=-1) - x + p[..., 0:1]


def bocquet2012_lorenz63(cycles: int) -> TwinSetup:
    """Sakov 2012's Lorenz-63 with R = I (DAPPER's bocquet2012, Bocquet and Sakov 2012 fig.
    11): the only difference."""
    return replace(sakov2012_lorenz63(cycles), obs_var=1.0)


def sakov2008_lorenz96(steps: int) -> TwinSetup:
    """Lorenz-96 with 40 variables of Sakov and Oke (2008) as DAPPER sets it: F = 8, RK4
    with dt 0.05, every variable observed every step with R = I, X0 ~ N(e_1, 0.001 I),
    burn-in 20 time units (400 steps)."""
    return TwinSetup(
        lorenz96_ring,
        (8.0,),
        (1.0,) + (0.0,) * 39,
        0.001,
        step=0.05,
        substeps=1,
        n_steps=steps + 1,
        obs_every=1,
        obs_var=1.0,
        burn_in=400,
    )


def bocquet_sakov2013_lorenz96(cycles: int) -> TwinSetup:
    """The same with observations every 0.2 time units (4 RK4 steps of 0.05; Bocquet and
    Sakov 2013, fig. 4, as DAPPER sets it), stored at the observation spacing; burn-in 20
    time units (100 cycles)."""
    return replace(sakov2008_lorenz96(cycles), step=0.2, substeps=4, burn_in=100)


def forcing_lorenz96(steps: int) -> TwinSetup:
    """Bocquet and Sakov (2013), section 3.3, as DAPPER's param_estim example sets it:
    Lorenz-96 (40 variables), truth F = 8, dt 0.05, every variable observed every step with
    R = I, states of the truth and the ensemble ~ N(0, 0.01 I), burn-in 5 time units (100
    steps). The assimilating ensemble's forcing prior is separate (``run_augmented_twin``)."""
    return replace(sakov2008_lorenz96(steps), x0_mean=(0.0,) * 40, x0_var=0.01, burn_in=100)


@dataclass(frozen=True)
class _Twin:
    """One twin run's truth (B, K, n), observations y (B, K, n) where ``mask`` (B, K),
    initial ensemble (B, N, n) and per-trial generators (their next draws are the
    method's)."""

    truth: np.ndarray
    y: np.ndarray
    mask: np.ndarray
    initial: np.ndarray
    rngs: list[np.random.Generator]


def simulate_twin(setup: TwinSetup, n_members: int, seeds: list[int]) -> _Twin:
    """The truth, its observations and the initial ensemble, all seeds as one batch."""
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
    return _Twin(truth, y, mask, initial, rngs)


def spatial_rms(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per-trial, per-step spatial RMS error (B, K)."""
    return np.sqrt(np.mean((estimate - truth) ** 2, axis=-1))


def run_twin(
    setup: TwinSetup,
    n_members: int,
    inflation: float,
    seeds: list[int],
    smoother: bool = False,
    damping: float = 1.0,
    deterministic: bool = False,
) -> TwinScores:
    """Run one truth, one observation record and one filter (plus smoother) per seed, all
    seeds as one batch; ``deterministic``: the DEnKF's analysis instead of perturbed
    observations."""
    twin = simulate_twin(setup, n_members, seeds)
    params = np.asarray(setup.params)

    def forecast(ensemble: np.ndarray) -> np.ndarray:
        return rk4_integrate(setup.field, ensemble, params, setup.step, setup.substeps)

    result = run_filter(
        twin.initial,
        forecast,
        twin.y,
        twin.mask,
        np.full(twin.truth.shape[-1], np.sqrt(setup.obs_var)),
        twin.rngs,
        FilterSettings(inflation=inflation, keep_gains=smoother, deterministic=deterministic),
    )
    scored = slice(setup.burn_in, None)
    per_step = spatial_rms(result.mean_a, twin.truth)[:, scored]
    per_seed_analysis = np.array(
        [row[m].mean() for row, m in zip(per_step, twin.mask[:, scored], strict=True)]
    )
    smoothed = np.nan
    if smoother:
        smoothed_mean = rts_smooth(result.mean_a, result.mean_f, result.gains, damping)
        smoothed = float(spatial_rms(smoothed_mean, twin.truth)[:, scored].mean())
    return TwinScores(
        float(per_seed_analysis.mean()),
        float(per_step.mean()),
        smoothed,
        per_seed_analysis,
        int(np.sum(result.lost_at >= 0)),
    )


def _smooth(twin: _Twin, setup: TwinSetup, initial: np.ndarray, settings: SmootherSettings) -> SmootherResult:
    """The iEnKS on a twin's observations from ``initial`` (B, N, n'); components past the
    state's n are parameters, constant under the forecast and read by the model."""
    dim = twin.truth.shape[-1]
    params = np.asarray(setup.params, dtype=float)

    def forecast(ensemble: np.ndarray, k: int, trials: np.ndarray) -> np.ndarray:
        if ensemble.shape[-1] == dim:
            return rk4_integrate(setup.field, ensemble, params, setup.step, setup.substeps)
        state, own = ensemble[..., :dim], ensemble[..., dim:]
        return np.concatenate(
            [rk4_integrate(setup.field, state, own, setup.step, setup.substeps), own], axis=-1
        )

    std = np.full(dim, np.sqrt(setup.obs_var))
    return run_smoother(initial, forecast, twin.y, twin.mask, std, twin.rngs, settings)


def _analysis_scores(result: SmootherResult, twin: _Twin, setup: TwinSetup) -> TwinScores:
    """DAPPER's rmse.a for the iEnKS: the analysis at each window end after burn-in (every
    window but the first ends at an observation here), and the smoothed mean at every step."""
    dim = twin.truth.shape[-1]
    ends = result.window_ends
    scored = ends >= setup.burn_in
    errors = spatial_rms(result.analysis_end[:, scored, :dim], twin.truth[:, ends[scored]])
    smoothed = spatial_rms(result.mean[..., :dim], twin.truth)[:, setup.burn_in :]
    return TwinScores(
        float(errors.mean()),
        np.nan,
        float(smoothed.mean()),
        errors.mean(axis=1),
        int(np.sum(result.lost_at >= 0)),
    )


def run_ienks_twin(
    setup: TwinSetup, n_members: int, settings: SmootherSettings, seeds: list[int]
) -> TwinScores:
    """The iEnKS (``methods.ensemble.ienks``) on the twin: ``analysis`` is the window-end
    analysis (DAPPER's rmse.a, with ``lag`` and ``shift`` in stored steps), ``smoother_all``
    the smoothed mean at every step after burn-in; ``filter_all`` is NaN."""
    twin = simulate_twin(setup, n_members, seeds)
    return _analysis_scores(_smooth(twin, setup, twin.initial, settings), twin, setup)


@dataclass(frozen=True)
class ParameterScores:
    """The augmented iEnKS: ``state`` its TwinScores; ``param_rmse`` the time mean after
    burn-in, over window ends and seeds, of the RMS error of the analysed parameter mean
    (DAPPER's rmse.param.a); ``final`` (S, P) the last analysed parameter means."""

    state: TwinScores
    param_rmse: float
    final: np.ndarray


def run_augmented_twin(
    setup: TwinSetup,
    n_members: int,
    settings: SmootherSettings,
    seeds: list[int],
    param_mean: tuple[float, ...],
    param_var: float,
) -> ParameterScores:
    """The iEnKS with the parameters appended to the state (their prior N(param_mean,
    param_var I), the truth's are ``setup.params``): only the state is observed."""
    twin = simulate_twin(setup, n_members, seeds)
    dim, n_params = twin.truth.shape[-1], len(param_mean)
    draws = np.stack([r.standard_normal((n_members, n_params)) for r in twin.rngs])
    initial = np.concatenate([twin.initial, np.asarray(param_mean) + np.sqrt(param_var) * draws], axis=-1)
    result = _smooth(twin, setup, initial, settings)
    scored = result.window_ends >= setup.burn_in
    errors = result.analysis_end[:, scored, dim:] - np.asarray(setup.params)
    return ParameterScores(
        _analysis_scores(result, twin, setup),
        float(np.sqrt(np.mean(errors**2, axis=-1)).mean()),
        result.final[..., dim:].mean(axis=1),
    )

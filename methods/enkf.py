"""Ensemble data-assimilation baselines (the paper's "operational gold standard"):

* ``enkf``: stochastic (perturbed-observation) EnKF with the true parameters, an oracle;
* ``enkf-aug``: the same filter with the parameters appended to the state as constant
  components, so it estimates them (scored by MAPE);
* ``enks``: an ensemble Rauch-Tung-Striebel smoother on top of the oracle filter, so every
  step of the reconstruction uses the future observations too (not in the paper: the
  strong classical baseline for full-trajectory reconstruction);
* ``enks-aug``: the same smoother on the augmented filter, so the smoothed states and
  parameters use every observation without the true parameters (not in the paper).

All four follow paper section 6.2 (50 members, inflation 1.02 on the analysis anomalies,
RK4 at the sample spacing, optionally in sub-steps) with one deliberate difference: the
initial ensemble is drawn from the training split's climatology (states pooled from
training trajectories, see ``methods.ensemble.climatology``), never from the test truth;
the paper's code seeded it around the true x(0). The prior of the augmented parameters is
the paper code's: training-range midpoint + N(0, (0.3 width)^2). The reconstruction is the
ensemble mean at every step (the analysis mean at observed steps; the smoothers: the
smoothed mean). The samples (``Reconstruction.samples``, scored by CRPS, coverage and
rank histograms) are the members behind that mean: the filters' analysis members, the
smoothers' smoothed members (``rts_smooth_members``), in float32 (30 Lorenz-96 trials of
50 members: 120 MB instead of 240 over the worker's wire; the smoothers keep the analysis
and forecast members of every step for the backward pass, 240 MB more for that batch).
Blown-up members are replaced and counted; a trial whose ensemble is lost
comes back NaN from that step on (from the smoothers, NaN at every step, since the backward
pass starts from the last one), with ``diverged`` in its diagnostics.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pidm_bench.core.interface import (
    Capabilities,
    Method,
    ObservationBatch,
    Reconstruction,
    TrainingData,
)
from pidm_bench.methods.ensemble import (
    Climatology,
    FilterResult,
    FilterSettings,
    rts_smooth,
    rts_smooth_members,
    run_filter,
)
from pidm_bench.science.integrators import rk4_integrate
from pidm_bench.systems import System
from pidm_bench.systems.base import VectorField

# advances the members (b, N, n) of the batch's trials ``trials`` by a step ``dt``
StepForecast = Callable[[np.ndarray, float, slice], np.ndarray]

# RK4 sub-steps per 0.05 sample, stated for every system (`python benchmarks/bench_enkf.py
# sweep --system NAME` measures them on the training and validation splits). On
# Rabinovich-Fabrikant single steps are stable with a margin of about 3 on the training
# split (max h|lambda| 0.6 against RK4's 2.8; no member resets; 2 and 4 sub-steps give the
# same validation RMSE); 2 sub-steps double that margin for states the training split does
# not visit (its stiffness grows as x^2), at 0.06 s of CPU per trajectory.
_SUBSTEPS = {"lorenz63": 1, "rossler": 1, "hyper5d": 1, "lorenz96": 1, "rabinovich_fabrikant": 2}
# The premise systems, by one rule: the fewest sub-steps that keep max h|lambda| on the
# training split under RK4's 2.8 and lose no ensemble on validation (30 trajectories, the
# sweep at 1, 2, 4, 8). Chaotic Rabinovich-Fabrikant: 0.25 at one step, the same RMSE at
# every count. Hindmarsh-Rose: 3.2 at one step (enkf validation RMSE 0.226, 0.165 from 2 on).
# Hyper-Rossler: 13.5 at one step (12 of 30 ensembles lost), 3.4 at 4, 1.7 at 8 (none lost;
# 10.6 and 10.9, within the spread of 4.6).
_PREMISE_SUBSTEPS = {"rabinovich_fabrikant_chaotic": 1, "hindmarsh_rose": 2, "hyper_rossler": 8}

_SHARED: dict[str, Any] = {
    "members": 50,
    "inflation": 1.02,
    "regularisation": 0.0,
    "derivative_clip": None,
    "state_clip": None,
    "blowup_factor": 10.0,
    "reset_jitter": 0.1,
    "climatology_trajectories": 100,
    "climatology_stride": 10,
    "param_prior_std": 0.3,
    # Decorrelation factor on the RTS gains (DAPPER uses 0.99): chosen on the validation
    # split, where it slightly lowers the error and stops rare backward blow-ups.
    "smoother_damping": 0.99,
    # Trials assimilated together (the runner's batches): the work is vectorised over them.
    # The smoothers keep (B, L-1, n, n) gains: 96 MB for 30 Lorenz-96 trials (n = 20), 106 MB
    # augmented (n = 21).
    "batch_size": 30,
}


def _profiles() -> dict[str, dict[str, Any]]:
    per_system = {name: {"substeps": k} for name, k in {**_SUBSTEPS, **_PREMISE_SUBSTEPS}.items()}
    smoke = {**_SHARED, "members": 16, "climatology_trajectories": 4, "per_system": per_system}
    cpu = {**_SHARED, "per_system": per_system}
    # Paper section 6.2 and its code: eps_reg 1e-4, derivative clip 1e6, single RK4 steps,
    # per-step state clip |x| <= 50 on Rabinovich-Fabrikant. The paper has no premise
    # systems: they keep the sub-steps chosen above.
    paper = {
        **_SHARED,
        "regularisation": 1e-4,
        "derivative_clip": 1e6,
        "per_system": {
            **per_system,
            **{name: {"substeps": 1} for name in _SUBSTEPS},
            "rabinovich_fabrikant": {"substeps": 1, "state_clip": 50.0},
        },
    }
    return {"smoke": smoke, "cpu": cpu, "paper": paper}


class _EnsembleMethod(Method):
    """What the four methods share: the climatology (fitted, saved, loaded), the model
    forecast, the per-trial random streams, the filter settings and the diagnostics."""

    version = "1"
    profiles = _profiles()

    def __init__(self, system: System, config: dict[str, Any] | None = None, device: str = "cpu") -> None:
        super().__init__(system, config, device)
        self.climatology: Climatology | None = None

    def fit_identity(self) -> dict[str, Any]:
        # Only the climatology is fitted, and all four methods share it.
        keys = ("climatology_trajectories", "climatology_stride")
        return {
            "method": "ensemble-climatology",
            "version": self.version,
            "config": {k: self.config[k] for k in keys},
        }

    def fit(self, data: TrainingData) -> dict[str, Any]:
        train = data.load("train", self.config["climatology_trajectories"])
        self.climatology = Climatology.from_trajectories(train.states, self.config["climatology_stride"])
        return {"climatology_states": len(self.climatology.states), "trajectories": len(train)}

    def save(self, directory: Path) -> None:
        self._fitted().save(directory)

    def load(self, directory: Path) -> None:
        self.climatology = Climatology.load(directory)

    def _fitted(self) -> Climatology:
        if self.climatology is None:
            raise RuntimeError(f"{self.name}: call fit() or load() before reconstruct()")
        return self.climatology

    def _rngs(self, batch: ObservationBatch) -> list[np.random.Generator]:
        return [np.random.default_rng(int(s)) for s in batch.seeds]

    def _initial_states(self, rngs: list[np.random.Generator]) -> np.ndarray:
        """(B, N, D) climatological members, each trial from its own stream."""
        climatology = self._fitted()
        return np.stack([climatology.draw(r, self.config["members"]) for r in rngs])

    def _field(self) -> VectorField:
        field, clip = self.system.vector_field, self.config["derivative_clip"]
        if clip is None:
            return field
        return lambda x, p: np.clip(field(x, p), -clip, clip)

    def _propagate(self, x: np.ndarray, p: np.ndarray, dt: float) -> np.ndarray:
        x = rk4_integrate(self._field(), x, p, dt, self.config["substeps"])
        clip = self.config["state_clip"]
        return x if clip is None else np.clip(x, -clip, clip)

    def _settings(self, keep_gains: bool) -> FilterSettings:
        return FilterSettings(
            inflation=self.config["inflation"],
            regularisation=self.config["regularisation"],
            blowup_bound=self.config["blowup_factor"] * self.system.amplitude_bound,
            reset_jitter=self.config["reset_jitter"],
            keep_gains=keep_gains,
            keep_members=True,
        )

    def _assimilate(
        self,
        batch: ObservationBatch,
        initial: np.ndarray,
        forecast: StepForecast,
        rngs: list[np.random.Generator],
        smooth: bool = False,
    ) -> tuple[FilterResult, np.ndarray | None, np.ndarray | None]:
        """The filter on the sample grid (and, with ``smooth``, the RTS smoothed means and
        members (B, N, L, n)), from
        ``initial`` (B, N, n); ``forecast(ensemble, dt, trials)`` advances the members of the
        batch's ``trials`` by ``dt``. Observations off the grid (``batch.obs_times``) are
        assimilated trial by trial on the union of the sample and observation times, and the
        results read back at the samples."""
        settings = self._settings(keep_gains=smooth)
        if batch.obs_times is None:
            result = run_filter(
                initial,
                lambda e: forecast(e, batch.dt, slice(None)),
                batch.y,
                batch.mask,
                batch.noise_std,
                rngs,
                settings,
                batch.channels,
            )
            if not smooth:
                return result, None, None
            return result, self._smoothed(result), self._smoothed_members(result)
        trials = [
            self._off_grid(batch, b, initial[b : b + 1], forecast, rngs[b], settings)
            for b in range(len(batch))
        ]
        results, smoothed, smoothed_members = zip(*trials, strict=True)
        joined = FilterResult(
            *(np.concatenate([getattr(r, f) for r in results]) for f in ("mean_f", "mean_a")),
            None,
            *(
                np.concatenate([getattr(r, f) for r in results])
                for f in ("final", "resets", "analyses", "lost_at", "members_a")
            ),
        )
        if not smooth:
            return joined, None, None
        return joined, np.concatenate(smoothed), np.concatenate(smoothed_members)

    def _smoothed(self, result: FilterResult) -> np.ndarray:
        return rts_smooth(result.mean_a, result.mean_f, result.gains, self.config["smoother_damping"])

    def _smoothed_members(self, result: FilterResult) -> np.ndarray:
        assert result.members_a is not None and result.members_f is not None
        damping = self.config["smoother_damping"]
        return rts_smooth_members(result.members_a, result.members_f, result.gains, damping)

    def _off_grid(
        self,
        batch: ObservationBatch,
        b: int,
        initial: np.ndarray,
        forecast: StepForecast,
        rng: np.random.Generator,
        settings: FilterSettings,
    ) -> tuple[FilterResult, np.ndarray | None, np.ndarray | None]:
        """Trial ``b`` on the union of its sample and observation times."""
        t_obs = batch.obs_times[b]
        seen = np.isfinite(t_obs)
        axis, where = np.unique(np.concatenate([batch.times, t_obs[seen]]), return_inverse=True)
        at_samples, at_obs = where[: len(batch.times)], where[len(batch.times) :]
        y = np.full((1, len(axis), batch.y.shape[-1]), np.nan)
        y[0, at_obs] = batch.obs_y[b][seen]
        mask = np.zeros((1, len(axis)), dtype=bool)
        mask[0, at_obs] = True
        steps = iter(np.diff(axis))  # run_filter forecasts once per step, in order
        result = run_filter(
            initial,
            lambda e: forecast(e, float(next(steps)), slice(b, b + 1)),
            y,
            mask,
            batch.noise_std,
            [rng],
            settings,
            batch.channels,
        )
        smoothed = members = None
        if settings.keep_gains:
            smoothed = self._smoothed(result)[:, at_samples]
            members = self._smoothed_members(result)[:, :, at_samples]
        lost = result.lost_at
        sample_lost = np.where(lost >= 0, np.searchsorted(at_samples, lost), -1)
        on_samples = FilterResult(
            result.mean_f[:, at_samples],
            result.mean_a[:, at_samples],
            None,
            result.final,
            result.resets,
            result.analyses,
            sample_lost,
            result.members_a[:, :, at_samples],
        )
        return on_samples, smoothed, members

    def _diagnostics(self, result: FilterResult) -> list[dict[str, Any]]:
        return [
            {
                "member_resets": int(resets),
                "analyses": int(analyses),
                "diverged": bool(lost >= 0),
                "lost_at_step": int(lost) if lost >= 0 else None,
                "substeps": int(self.config["substeps"]),
            }
            for resets, analyses, lost in zip(result.resets, result.analyses, result.lost_at, strict=True)
        ]


class EnKF(_EnsembleMethod):
    """Stochastic EnKF with the true parameters (oracle); reconstruction = ensemble mean."""

    name = "enkf"
    capabilities = Capabilities(
        oracle=True, trainable=True, partial_observation=True, irregular_times=True, probabilistic=True
    )

    def _run(
        self, batch: ObservationBatch, smooth: bool
    ) -> tuple[FilterResult, np.ndarray | None, np.ndarray | None]:
        rngs = self._rngs(batch)
        params = np.asarray(batch.true_params, dtype=float)[:, None, :]

        def forecast(ensemble: np.ndarray, dt: float, trials: slice) -> np.ndarray:
            return self._propagate(ensemble, params[trials], dt)

        return self._assimilate(batch, self._initial_states(rngs), forecast, rngs, smooth)

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        result, _, _ = self._run(batch, smooth=False)
        return Reconstruction(
            states=result.mean_a, samples=result.members_a, diagnostics=self._diagnostics(result)
        )


class EnKS(EnKF):
    """Ensemble RTS smoother on the oracle EnKF: the smoothed mean at every step."""

    name = "enks"

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        result, states, members = self._run(batch, smooth=True)
        return Reconstruction(states=states, samples=members, diagnostics=self._diagnostics(result))


class AugmentedEnKF(_EnsembleMethod):
    """Stochastic EnKF on the state augmented with the parameters (constant under the
    forecast), the paper code's EnKF; parameter estimate = final ensemble mean."""

    name = "enkf-aug"
    capabilities = Capabilities(
        estimates_parameters=True,
        trainable=True,
        partial_observation=True,
        irregular_times=True,
        probabilistic=True,
    )

    def _initial_params(self, rngs: list[np.random.Generator]) -> np.ndarray:
        """(B, N, P): training-range midpoint + N(0, (param_prior_std x width)^2)."""
        ranges = self.system.ranges("train")
        std = self.config["param_prior_std"] * (ranges[:, 1] - ranges[:, 0])
        shape = (self.config["members"], len(ranges))
        return np.stack([ranges.mean(axis=1) + std * r.standard_normal(shape) for r in rngs])

    def _run(
        self, batch: ObservationBatch, smooth: bool
    ) -> tuple[FilterResult, np.ndarray | None, np.ndarray | None]:
        """The filter on the augmented ensemble (B, N, D + P), states first: the forecast
        propagates each member's state with its own parameters and keeps the parameters."""
        rngs = self._rngs(batch)
        initial = np.concatenate([self._initial_states(rngs), self._initial_params(rngs)], axis=-1)
        dim = self.system.state_dim

        def forecast(ensemble: np.ndarray, dt: float, trials: slice) -> np.ndarray:
            params = ensemble[..., dim:]
            return np.concatenate([self._propagate(ensemble[..., :dim], params, dt), params], axis=-1)

        return self._assimilate(batch, initial, forecast, rngs, smooth)

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        result, _, _ = self._run(batch, smooth=False)
        dim = self.system.state_dim
        assert result.members_a is not None
        return Reconstruction(
            states=result.mean_a[..., :dim],
            samples=result.members_a[..., :dim],
            params=result.final[..., dim:].mean(axis=1),
            diagnostics=self._diagnostics(result),
        )


class AugmentedEnKS(AugmentedEnKF):
    """Ensemble RTS smoother on the augmented EnKF (not in the paper): states and parameters
    smoothed together with the same damped gains as ``enks``, so both use every
    observation, and no true parameters are needed; parameter estimate = the time mean of
    the smoothed parameter channels.

    Why that estimate: a parameter's forecast is its analysis, so its row of every backward
    gain J_k is exactly e_p. Undamped, the smoothed parameter is therefore the filter's
    final mean at every step (enkf-aug's estimate, nothing gained; member resets aside,
    which shift the parameter mean), and damping only the state rows breaks the smoother
    (the state corrections stop matching the undamped parameter correction: on 10 Rossler
    validation trials RMSE 0.77, against the filter's 0.51 and the smoother's 0.21). Damped
    like the states (x^s_k = x^a_k + d J_k (x^s_{k+1} - x^f_{k+1}) in every row), the
    smoothed parameter at step k is a backward exponential average, over about
    1 / (1 - d) = 100 steps, of the filter's wandering parameter means, and its time mean
    weights every filter mean after the first ~100 steps alike. On validation trials
    val[10:100] that time mean has the final mean's MAPE on Lorenz-63, Rossler and
    Lorenz-96 (paired differences within two standard errors), a lower one on Hyper5D (3.9
    against 4.7% on its first parameter) and on Rabinovich-Fabrikant (7.8 and 7.5 against
    11.6 and 11.7%); the smoothed value at step 0 is far worse (it averages the
    prior-dominated first steps). The shared damping 0.99 suits this smoother too: on
    val[10:50] its state RMSE is below the undamped one's on four systems and level on
    Hyper5D."""

    name = "enks-aug"

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        result, smoothed, members = self._run(batch, smooth=True)
        dim = self.system.state_dim
        assert smoothed is not None and members is not None
        return Reconstruction(
            states=smoothed[..., :dim],
            samples=members[..., :dim],
            params=smoothed[..., dim:].mean(axis=1),
            diagnostics=self._diagnostics(result),
        )

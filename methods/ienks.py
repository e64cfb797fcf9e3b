"""The iterative ensemble Kalman smoother as benchmark methods (not in the paper; the
state of the art a data-assimilation reviewer names first, issue 27):

* ``ienks``: the iEnKS with the true parameters, an oracle like ``enks``;
* ``ienks-aug``: the same with the parameters appended to the state as constant
  components, so it estimates them (enkf-aug's prior: training-range midpoint +
  N(0, (0.3 width)^2)); estimate = the parameter mean of the last analysed ensemble, which
  has seen every observation.

The algorithm is ``methods.ensemble.ienks`` (SDA, transform variant, Gauss-Newton over a
window of ``lag`` sample steps moved by ``shift``). Everything else is the EnKF's: 50
members, the training climatology as the initial ensemble (shared with the EnKF family's
fitted state), the RK4 sub-steps per system of ``methods.enkf``, inflation on the analysed
anomalies, blown-up members replaced and counted.

The reconstruction at step k is the mean of the last window starting at or before k: its
smoothed ensemble at the window start propagated to k, so every step has seen the
observations up to ``lag - shift + 1`` steps after it or more (with lag = shift, the
whole window: a fixed-interval smoother per window; the last window gives all its steps,
to the record's end). ``samples`` are those members, in float32: 30 Lorenz-96
trials of 50 members over 1000 steps are 120 MB (Lorenz-63: 18 MB).

Knobs, chosen like the EnKF's (fixed by the literature and a validation sweep, not by
the learned methods' optuna study, docs/tuning.md): 50 members and inflation 1.02 as the
EnKF; at most 10 Gauss-Newton iterations stopped at DAPPER's tolerance 1e-5; the
transform variant with DAPPER's random mean-preserving rotation and a halved step where
a Gauss-Newton step raised the cost; ``lag`` = ``shift`` = 3 sample steps. The sweep
(``python benchmarks/ienks_sweep.py``; Lorenz-63 val[0:12], the benchmark protocol; mean
RMSE, enkf 2.95, enks 2.40): with S = L, L = 1 / 2 / 3 / 4 / 5 / 10 / 20 gave
2.74 / 2.65 / 2.54 / 2.65 / 2.70 / 2.93 / 4.05; overlapping windows were worse (L 10:
S 5 4.82 against S 10 2.93; L 20: S 10 5.20 against S 20 4.05), as SDA keeps the
overlap's observations only through the Gaussian prior at the window start; without the
rotation 2.94 (L 3), the bundle variant (1e-4) 2.49, inflation 1.05 2.63; without the
step control 2.52 at L 3 but a lost trial at L 10.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pidm_bench.core.interface import Capabilities, ObservationBatch, Reconstruction
from pidm_bench.methods.enkf import AugmentedEnKF, EnKF
from pidm_bench.methods.enkf import _profiles as _enkf_profiles
from pidm_bench.methods.ensemble.ienks import Forecast, SmootherResult, SmootherSettings, run_smoother

_SMOOTHER = {
    "lag": 3,
    "shift": 3,
    "iterations": 10,
    "tolerance": 1e-5,
    "bundle": 1.0,
    "rotate": True,
    "backtrack": True,
}
# read by the EnKF's filter or RTS smoother only
_UNUSED = ("regularisation", "smoother_damping")


def _profiles() -> dict[str, dict[str, Any]]:
    """The EnKF's profiles (members, inflation, sub-steps per system, blow-up handling,
    climatology) with the window's settings."""
    return {
        name: {**{k: v for k, v in config.items() if k not in _UNUSED}, **_SMOOTHER}
        for name, config in _enkf_profiles().items()
    }


class _SmootherMethod:
    """What the two share: the smoother's settings, its run on a batch, the diagnostics."""

    config: dict[str, Any]
    system: Any

    def _smooth(
        self, batch: ObservationBatch, initial: np.ndarray, forecast: Forecast, rngs: list
    ) -> SmootherResult:
        if batch.obs_times is not None:
            raise ValueError(
                f"{type(self).__name__} assimilates on the sample grid only (no irregular_times)"
            )
        settings = SmootherSettings(
            lag=self.config["lag"],
            shift=self.config["shift"],
            iterations=self.config["iterations"],
            tolerance=self.config["tolerance"],
            inflation=self.config["inflation"],
            blowup_bound=self.config["blowup_factor"] * self.system.amplitude_bound,
            reset_jitter=self.config["reset_jitter"],
            keep_members=True,
            bundle=self.config["bundle"],
            rotate=self.config["rotate"],
            backtrack=self.config["backtrack"],
        )
        return run_smoother(
            initial, forecast, batch.y, batch.mask, batch.noise_std, rngs, settings, batch.channels
        )

    def _smoother_diagnostics(self, result: SmootherResult) -> list[dict[str, Any]]:
        rows = []
        for b, lost in enumerate(result.lost_at):
            used = result.iterations[b]
            analysed = used[used > 0]
            rows.append(
                {
                    "member_resets": int(result.resets[b]),
                    "windows": len(used),
                    "analyses": len(analysed),
                    "iterations_mean": float(analysed.mean()) if analysed.size else 0.0,
                    "iterations_max": int(used.max()),
                    "diverged": bool(lost >= 0),
                    "lost_at_step": int(lost) if lost >= 0 else None,
                    "substeps": int(self.config["substeps"]),
                }
            )
        return rows


class IEnKS(_SmootherMethod, EnKF):
    """The iEnKS with the true parameters (oracle); reconstruction = smoothed mean."""

    name = "ienks"
    profiles = _profiles()
    capabilities = Capabilities(oracle=True, trainable=True, partial_observation=True, probabilistic=True)

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        rngs = self._rngs(batch)
        params = np.asarray(batch.true_params, dtype=float)[:, None, :]

        def forecast(ensemble: np.ndarray, k: int, trials: np.ndarray) -> np.ndarray:
            return self._propagate(ensemble, params[trials], batch.dt)

        result = self._smooth(batch, self._initial_states(rngs), forecast, rngs)
        return Reconstruction(
            states=result.mean, samples=result.members, diagnostics=self._smoother_diagnostics(result)
        )


class AugmentedIEnKS(_SmootherMethod, AugmentedEnKF):
    """The iEnKS on the state augmented with the parameters (constant under the forecast);
    parameter estimate = the last analysed ensemble's parameter mean."""

    name = "ienks-aug"
    profiles = _profiles()
    capabilities = Capabilities(
        estimates_parameters=True, trainable=True, partial_observation=True, probabilistic=True
    )

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        rngs = self._rngs(batch)
        initial = np.concatenate([self._initial_states(rngs), self._initial_params(rngs)], axis=-1)
        dim = self.system.state_dim

        def forecast(ensemble: np.ndarray, k: int, trials: np.ndarray) -> np.ndarray:
            params = ensemble[..., dim:]
            return np.concatenate([self._propagate(ensemble[..., :dim], params, batch.dt), params], axis=-1)

        result = self._smooth(batch, initial, forecast, rngs)
        assert result.members is not None
        return Reconstruction(
            states=result.mean[..., :dim],
            params=result.final[..., dim:].mean(axis=1),
            samples=result.members[..., :dim],
            diagnostics=self._smoother_diagnostics(result),
        )

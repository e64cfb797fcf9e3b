"""The floors: interpolation between observed times, per state channel. A learned method
that does worse than these is broken."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline as _ScipyCubicSpline

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction

_NO_CONFIG = {"smoke": {}, "cpu": {}, "paper": {}}


def _per_trial(batch: ObservationBatch, interpolate) -> Reconstruction:
    """Apply ``interpolate(knot_times, knot_values (K, D), times) -> (L, D)`` to each trial,
    its knots the observed samples or, off the grid, its observation times."""
    out = np.empty(batch.y.shape)
    for b in range(len(batch)):
        if batch.obs_times is None:
            observed = batch.mask[b]
            knots, values = batch.times[observed], batch.y[b, observed]
        else:
            seen = np.isfinite(batch.obs_times[b])
            knots, values = batch.obs_times[b, seen], batch.obs_y[b, seen]
        out[b] = interpolate(knots, values, batch.times)
    return Reconstruction(states=out)


# Interpolation fills a channel only from its own observations: it cannot run on partial
# observation, but takes observation times anywhere.
_CAPABILITIES = Capabilities(irregular_times=True)


class LinearInterp(Method):
    """Piecewise-linear interpolation of the noisy observations; constant beyond the first
    and last observed times."""

    name = "linear-interp"
    capabilities = _CAPABILITIES
    profiles = _NO_CONFIG

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        return _per_trial(
            batch,
            lambda knots, values, t: np.stack(
                [np.interp(t, knots, values[:, c]) for c in range(values.shape[1])], axis=1
            ),
        )


class CubicSpline(Method):
    """A not-a-knot cubic spline through the noisy observations (scipy), held constant
    beyond the first and last observed times rather than extrapolated."""

    name = "cubic-spline"
    capabilities = _CAPABILITIES
    profiles = _NO_CONFIG

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        return _per_trial(
            batch,
            lambda knots, values, t: _ScipyCubicSpline(knots, values, axis=0)(
                np.clip(t, knots[0], knots[-1])
            ),
        )

"""The floors: interpolation between observed times, per state channel. A learned method
that does worse than these is broken."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline as _ScipyCubicSpline

from pidm_bench.interface import Capabilities, Method, ObservationBatch, Reconstruction

_NO_CONFIG = {"smoke": {}, "cpu": {}, "paper": {}}


class LinearInterp(Method):
    """Piecewise-linear interpolation of the noisy observations; constant beyond the first
    and last observed times."""

    name = "linear-interp"
    capabilities = Capabilities()
    profiles = _NO_CONFIG

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        t = batch.times
        out = np.empty(batch.y.shape)
        for b in range(len(batch)):
            observed = batch.mask[b]
            for c in range(batch.y.shape[-1]):
                out[b, :, c] = np.interp(t, t[observed], batch.y[b, observed, c])
        return Reconstruction(states=out)


class CubicSpline(Method):
    """A not-a-knot cubic spline through the noisy observations (scipy), held constant
    beyond the first and last observed times rather than extrapolated."""

    name = "cubic-spline"
    capabilities = Capabilities()
    profiles = _NO_CONFIG

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        t = batch.times
        out = np.empty(batch.y.shape)
        for b in range(len(batch)):
            observed = batch.mask[b]
            knots = t[observed]
            spline = _ScipyCubicSpline(knots, batch.y[b, observed], axis=0)
            inside = spline(np.clip(t, knots[0], knots[-1]))
            out[b] = inside
        return Reconstruction(states=out)

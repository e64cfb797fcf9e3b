"""An example plugin for pidm-bench: zero-order hold of the last observation.

It is deliberately simple: the point is the shape of a plugin (a Method subclass, its
capabilities and profiles, and the entry point in pyproject.toml)."""

from __future__ import annotations

import time

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction


class HoldLast(Method):
    """Each step takes the most recent observation (the first one before it is observed).

    ``delay_s`` sleeps per trial: a stand-in for an expensive method, used by the suite's
    own tests of interrupted runs."""

    name = "hold-last"
    version = "1"
    capabilities = Capabilities()
    profiles = {"smoke": {"delay_s": 0.0}, "cpu": {"delay_s": 0.0}, "paper": {"delay_s": 0.0}}

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        out = np.empty(batch.y.shape)
        steps = np.arange(batch.mask.shape[1])
        for b in range(len(batch)):
            observed = np.nonzero(batch.mask[b])[0]
            last = np.searchsorted(observed, steps, side="right") - 1
            out[b] = batch.y[b, observed[np.clip(last, 0, None)]]
            time.sleep(float(self.config.get("delay_s", 0.0)))
        return Reconstruction(states=out)

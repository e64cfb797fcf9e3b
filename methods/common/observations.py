"""Benchmark-style observations of clean training trajectories, for the learned methods
that train or select models on what a test trial looks like (masks and noisy values drawn
with the same protocol as the frozen test sets, but from training-side seeds)."""

from __future__ import annotations

import numpy as np

from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, get_protocol


def observe_split(
    states: np.ndarray, normalisation: Normalisation, seed: int, protocol: str = DEFAULT_PROTOCOL
) -> tuple[np.ndarray, np.ndarray]:
    """Observe every trajectory of ``states`` (N, L, D, physical units) with ``protocol``.

    Trajectory ``i`` uses the seed ``SeedSequence([seed, i])``, so a subset observes the
    same way as the whole. Returns ``mask`` (N, L) bool and ``y_norm`` (N, L, D), the
    noisy observations in normalised units, NaN where unobserved.
    """
    proto = get_protocol(protocol)
    masks, ys = [], []
    for i, traj in enumerate(states):
        traj_seed = int(np.random.SeedSequence([int(seed), i]).generate_state(1)[0])
        mask, y_norm, _ = proto.observe(traj, normalisation, traj_seed)
        masks.append(mask)
        ys.append(y_norm)
    return np.stack(masks), np.stack(ys)

"""Turning frozen test sets into what a method may see, and training splits into the lazy
loader a method's ``fit`` receives."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pidm_bench.core.interface import ObservationBatch, TrainingData
from pidm_bench.data.api import load_training_set
from pidm_bench.data.manifest import load_manifest, system_entry
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.store import TestSet
from pidm_bench.systems import get_system


def method_seed(observation_seed: int) -> int:
    """A trial's seed for the method's own randomness, fixed by the trial alone."""
    return int(np.random.SeedSequence([int(observation_seed), 0x5EED]).generate_state(1)[0])


def make_batch(ts: TestSet, indices: Sequence[int], oracle: bool = False) -> ObservationBatch:
    """The observations of trials ``indices`` of ``ts``; true parameters only for oracles."""
    idx = np.asarray(indices, dtype=int)
    return ObservationBatch(
        system=ts.system,
        times=ts.times.copy(),
        mask=ts.mask[idx].copy(),
        y=ts.y[idx].copy(),
        y_norm=ts.y_norm[idx].copy(),
        noise_std=ts.noise_std_norm * ts.normalisation.state_scale,
        noise_std_norm=ts.noise_std_norm,
        normalisation=ts.normalisation,
        seeds=np.array([method_seed(s) for s in ts.observation_seeds[idx]], dtype=np.int64),
        true_params=ts.params[idx].copy() if oracle else None,
        channels=None if ts.channels is None else ts.channels.copy(),
        obs_times=None if ts.obs_times is None else ts.obs_times[idx].copy(),
        obs_y=None if ts.obs_y is None else ts.obs_y[idx].copy(),
        obs_y_norm=None if ts.obs_y_norm is None else ts.obs_y_norm[idx].copy(),
    )


def make_training_data(system: str, workers: int = 2, progress: bool = True) -> TrainingData:
    """The lazy training-data handle for ``system`` (regenerates into the cache on demand)."""
    entry = system_entry(load_manifest(), system)
    return TrainingData(
        system=get_system(system),
        normalisation=Normalisation.from_dict(entry["normalisation"]),
        loader=lambda split, n: load_training_set(system, split, n, workers=workers, progress=progress),
    )

"""Observing trajectories under a protocol: the masks, noise and (for irregular protocols)
off-grid times that turn clean trajectories into a test set. Used to freeze the test files
(``build``), to derive other protocols from the frozen truth and to observe validation
trials (``api``)."""

from __future__ import annotations

import numpy as np

from pidm_bench.data.generate import GeneratorSettings, Trajectory
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.protocols import Protocol
from pidm_bench.data.splits import SPLITS, SplitSpec
from pidm_bench.data.store import TestSet
from pidm_bench.systems import get_system


def make_test_set(
    system_name: str,
    split: str,
    trajs: list[Trajectory],
    normalisation: Normalisation,
    protocol: Protocol,
    *,
    spec: SplitSpec | None = None,
) -> TestSet:
    """Draw and freeze the observations of each test trajectory under ``protocol``, from the
    seeds of ``spec`` (default: the suite's ``split``; a private test set passes its own)."""
    spec = spec or SPLITS[split]
    system = get_system(system_name)
    states = np.stack([t.states for t in trajs])
    params = np.stack([t.params for t in trajs])
    times = GeneratorSettings().kept_times
    seeds = [protocol.observation_seed(spec.seed, i) for i in spec.indices]
    channels = protocol.channels(system.state_dim, system.partial_channels)
    ts = TestSet(
        system=system,
        split=split,
        protocol=protocol.name,
        states=states,
        params=params,
        mask=np.zeros(states.shape[:2], dtype=bool),
        y_norm=np.full(states.shape, np.nan),
        y=np.full(states.shape, np.nan),
        times=times,
        tail_regimes=np.array([t.tail_regime for t in trajs]),
        trajectory_seeds=np.full(len(trajs), spec.seed),
        trajectory_indices=np.asarray(spec.indices),
        observation_seeds=np.asarray(seeds),
        normalisation=normalisation,
        noise_std_norm=protocol.noise_std,
        channels=None if channels.all() else channels,
    )
    if protocol.kind == "irregular":
        _observe_off_grid(ts, protocol)
        return ts
    for i, seed in enumerate(seeds):
        ts.mask[i], ts.y_norm[i], ts.y[i] = protocol.observe(states[i], normalisation, seed, ts.channels)
    return ts


# DP5 sub-steps from the preceding sample to an off-grid observation time: h <= 0.0025,
# whose local error (~h^6) is far below the float32 rounding of the frozen sample it starts from
_OFF_GRID_SUBSTEPS = 20


def _observe_off_grid(ts: TestSet, protocol: Protocol) -> None:
    """Fill ``ts.obs_*``: each trial's Poisson observation times, the truth there (integrated
    from the preceding frozen sample), and the noisy observations of it."""
    from pidm_bench.science.integrators import dp5_step

    dt = float(ts.times[1] - ts.times[0])
    drawn = []
    for i, seed in enumerate(ts.observation_seeds):
        t_obs = protocol.observation_times(ts.times, int(seed))
        k = np.minimum(((t_obs - ts.times[0]) / dt).astype(int), len(ts.times) - 1)
        x = ts.states[i, k].astype(float)
        h = (t_obs - ts.times[k])[:, None] / _OFF_GRID_SUBSTEPS
        for _ in range(_OFF_GRID_SUBSTEPS):
            x = dp5_step(ts.system.vector_field, x, ts.params[i][None, :], h)
        noise = np.random.default_rng([int(seed), 1]).normal(0.0, protocol.noise_std, size=x.shape)
        drawn.append((t_obs, ts.normalisation.normalise_states(x) + noise))
    width = max(len(t) for t, _ in drawn)
    n, d = len(drawn), ts.states.shape[-1]
    ts.obs_times = np.full((n, width), np.nan)
    ts.obs_y_norm = np.full((n, width, d), np.nan)
    for i, (t_obs, y_norm) in enumerate(drawn):
        ts.obs_times[i, : len(t_obs)] = t_obs
        ts.obs_y_norm[i, : len(t_obs)] = y_norm
    ts.obs_y = ts.normalisation.denormalise_states(ts.obs_y_norm)

"""Reconstruction error against the distance to the nearest observation, on validation
trajectories (never the frozen test files): does a method use the observations next to
a gap, or only the ones it lands on?

    python benchmarks/error_by_gap.py --system rossler --methods csdi,linear-interp --trials 4

Each method is the ``cpu`` profile, trained or loaded from the model cache exactly as
``pidm-bench run`` would; the trials are ``val[first:first + trials]`` observed with the
benchmark protocol (pick ``--first`` beyond the methods' early-stopping share of val).
Prints one row per distance band: RMSE in physical units over the entries in that band.
"""

from __future__ import annotations

import argparse

import numpy as np
from tabulate import tabulate

from pidm_bench.data.api import load_validation_trials
from pidm_bench.data.batching import make_batch
from pidm_bench.systems import get_system
from pidm_bench.tuning import fitted_cpu_method

BANDS = [(0, 0), (1, 1), (2, 3), (4, 7), (8, 15), (16, 10_000)]


def distance_to_observation(mask: np.ndarray) -> np.ndarray:
    """Steps from each index to the nearest observed one, per trial: mask (B, L) -> (B, L)."""
    steps = np.arange(mask.shape[1])
    return np.stack([np.abs(steps[:, None] - np.flatnonzero(m)[None]).min(axis=1) for m in mask])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="rossler")
    parser.add_argument("--methods", default="csdi,linear-interp")
    parser.add_argument("--first", type=int, default=50)
    parser.add_argument("--trials", type=int, default=4)
    args = parser.parse_args()

    system = get_system(args.system)
    val = load_validation_trials(args.system)
    indices = list(range(args.first, args.first + args.trials))
    batch, truth = make_batch(val, indices), val.states[indices]
    distance = distance_to_observation(batch.mask)
    errors = {}
    for name in args.methods.split(","):
        method, _ = fitted_cpu_method(name, system, {})
        errors[name] = method.reconstruct(batch).states - truth
    rows = []
    for lo, hi in BANDS:
        band = (distance >= lo) & (distance <= hi)
        rmse = [float(np.sqrt(np.mean(err[band] ** 2))) for err in errors.values()]
        rows.append([f"{lo}-{hi}" if hi < 10_000 else f"{lo}+", int(band.sum()), *rmse])
    print(tabulate(rows, headers=["steps to nearest obs.", "trial-steps", *errors], floatfmt=".3f"))


if __name__ == "__main__":
    main()

"""The validation sweep that chose the iEnKS's window (``methods/ienks.py``): the cpu
profile's ``ienks`` with each (lag, shift, bundle, inflation) on validation trials of one system,
observed with the benchmark protocol (never the test files), against the EnKF and the
EnKS; prints the mean RMSE, the diverged trials and the CPU seconds per trajectory.

    python benchmarks/ienks_sweep.py --system lorenz63 --trials 12
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from pidm_bench.core.registry import get_method
from pidm_bench.data.api import load_validation_trials
from pidm_bench.data.batching import make_batch, make_training_data
from pidm_bench.systems import get_system
from pidm_bench.tuning import rmse_per_trial


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="lorenz63")
    parser.add_argument("--trials", type=int, default=12)
    parser.add_argument("--lags", default="10,20,40")
    parser.add_argument("--shifts", default="5,10")
    parser.add_argument("--bundles", default="1e-4,1")
    parser.add_argument("--inflations", default="1.02")
    parser.add_argument("--method", default="ienks")
    args = parser.parse_args()
    system = get_system(args.system)
    val = load_validation_trials(args.system)
    data = make_training_data(args.system, progress=False)
    batches = {oracle: make_batch(val, list(range(args.trials)), oracle=oracle) for oracle in (False, True)}
    truth = val.states[: args.trials]
    baselines = ["enkf", "enks"] if args.method == "ienks" else ["enkf-aug", "enks-aug"]
    settings: list[tuple[str, dict]] = [(name, {}) for name in baselines]
    lags, shifts = (int(v) for v in args.lags.split(",")), [int(v) for v in args.shifts.split(",")]
    bundles = [float(v) for v in args.bundles.split(",")]
    inflations = [float(v) for v in args.inflations.split(",")]
    for lag, shift, bundle, inflation in itertools.product(lags, shifts, bundles, inflations):
        if shift <= lag:
            settings.append(
                (args.method, {"lag": lag, "shift": shift, "bundle": bundle, "inflation": inflation})
            )
    climatology = None
    for name, overrides in settings:
        cls = get_method(name)
        method = cls(system, {**cls.default_config("cpu", system), **overrides})
        if climatology is None:
            method.fit(data)
            climatology = method.climatology
        method.climatology = climatology
        start = time.process_time()
        out = method.reconstruct(batches[cls.capabilities.oracle])
        seconds = (time.process_time() - start) / args.trials
        rmse = rmse_per_trial(out.states, truth)
        diverged = sum(bool(d.get("diverged")) for d in out.diagnostics)
        finite = rmse[np.isfinite(rmse)]
        print(
            f"{name:10s} {overrides!s:45s} rmse {np.mean(np.where(np.isfinite(rmse), rmse, 999)):7.3f} "
            f"(finite {finite.mean() if finite.size else np.nan:.3f}) diverged {diverged} "
            f"{seconds:.3f} s/traj",
            flush=True,
        )


if __name__ == "__main__":
    main()

"""Tune a method on the validation split only (never the frozen test files).

Trains (or loads from the model cache, so an official run with the same training keys
reuses the network) one configuration, then reconstructs validation trajectories that
early stopping did not see (``val[n_val:n_val + trials]``, or ``val[first:first + trials]``
with ``--first``), observed with the benchmark protocol exactly as the frozen test files
are, and prints RMSE per variant:

    python benchmarks/tune_on_validation.py --system lorenz63 --set epochs=36 --trials 8

The systematic search is ``pidm-bench tune`` (docs/tuning.md); this script scores one
configuration, e.g. a tuned profile beside the interpolation floors on trials no study saw:

    python benchmarks/tune_on_validation.py --system rossler --first 62 --trials 12 \
        --methods pidm-dp,csdi,gru-ode,esn,linear-interp,cubic-spline

``--set KEY=VALUE`` (JSON values) overrides the ``cpu`` profile of every method named in
``--methods`` (default pidm-dp,ddpm-prior: the variants share one network). Results go to
stdout as one JSON line per method (with the fit facts, wall and process CPU seconds), so a
sweep is a shell loop.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from pidm_bench.cli.arguments import parse_overrides
from pidm_bench.data.api import load_validation_trials
from pidm_bench.data.batching import make_batch
from pidm_bench.systems import get_system
from pidm_bench.tuning import fitted_cpu_method, held_out_trials, rmse_per_trial


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="lorenz63")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--first", type=int, default=None, help="first validation trial (default: n_val)")
    parser.add_argument("--methods", default="pidm-dp,ddpm-prior")
    args = parser.parse_args()

    system = get_system(args.system)
    overrides = parse_overrides(args.set)
    val = load_validation_trials(args.system)
    for name in args.methods.split(","):
        cpu = time.process_time()
        method, fit = fitted_cpu_method(name, system, overrides)
        fit_cpu = time.process_time() - cpu
        if args.first is None:
            held_out = held_out_trials(method.config, args.trials)
        else:
            held_out = list(range(args.first, args.first + args.trials))
        batch = make_batch(val, held_out)
        start, cpu = time.perf_counter(), time.process_time()
        rec = method.reconstruct(batch)
        seconds, rec_cpu = time.perf_counter() - start, time.process_time() - cpu
        rmse = rmse_per_trial(rec.states, val.states[held_out])
        print(
            json.dumps(
                {
                    "system": args.system,
                    "method": name,
                    "overrides": overrides,
                    "val_trials": held_out,
                    "rmse_mean": round(float(rmse.mean()), 4),
                    "rmse_std": round(float(rmse.std(ddof=1)), 4),
                    "rmse_per_trial": [round(float(r), 3) for r in rmse],  # paired comparisons
                    "reconstruct_seconds": round(seconds, 1),
                    "reconstruct_cpu_s_per_trajectory": round(rec_cpu / len(held_out), 3),
                    "fit_seconds": fit.get("fit_seconds"),
                    "fit_cpu_s": round(fit_cpu, 1),
                    "threads": torch.get_num_threads(),
                    "fit_cached": fit.get("cached"),
                    "best_val_loss": (fit.get("facts") or {}).get("best_val_loss"),
                    "epochs_run": (fit.get("facts") or {}).get("epochs_run"),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()

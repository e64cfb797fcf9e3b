"""Where in the reverse process PIDM-DP's guidance is skipped as non-finite, on validation
trials (never the frozen test files), with the network the ``cpu`` profile caches:

    python benchmarks/guidance_skips.py --system rabinovich_fabrikant --trials 8

A loss hook counts, at every sampler step, the trials whose guidance loss is not finite;
each trial's skip count and least skipped t (``guidance_last_skip_t``) come from the
method's own diagnostics, which also count non-finite gradients.
"""

from __future__ import annotations

import argparse

import torch

from pidm_bench.cli.arguments import parse_overrides
from pidm_bench.data.api import load_validation_trials
from pidm_bench.data.batching import make_batch
from pidm_bench.methods.pidm_dp.config import sampler_settings
from pidm_bench.methods.pidm_dp.sampler import reverse_times
from pidm_bench.systems import get_system
from pidm_bench.tuning import fitted_cpu_method, held_out_trials, rmse_per_trial


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="rabinovich_fabrikant")
    parser.add_argument("--method", default="pidm-dp")
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--every", type=int, default=10, help="print every n-th sampler step")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()

    system = get_system(args.system)
    method, _ = fitted_cpu_method(args.method, system, parse_overrides(args.set))
    config = method.config
    val = load_validation_trials(args.system)
    held_out = held_out_trials(config, args.trials)

    nonfinite: dict[int, int] = {}

    def count(step: int, total: torch.Tensor) -> torch.Tensor:
        nonfinite[step] = int((~torch.isfinite(total)).sum())
        return total

    rec = method.reconstruct(make_batch(val, held_out), hook=count)
    rmse = rmse_per_trial(rec.states, val.states[held_out]).mean()
    times = reverse_times(config["T"], sampler_settings(config, system))
    print(f"{args.method} on {args.system} val{held_out[0]}:{held_out[-1] + 1}: RMSE {rmse:.4f}")
    print("per trial: skipped steps", [d["guidance_skipped_nonfinite"] for d in rec.diagnostics])
    print("per trial: least skipped t", [d["guidance_last_skip_t"] for d in rec.diagnostics])
    steps = sorted(nonfinite)
    print(f"sampler steps with a non-finite loss: {sum(nonfinite[s] > 0 for s in steps)} of {len(steps)}")
    for s in steps[:: args.every]:
        print(f"  step {s:4d}  t = {times[s]:4d}  trials with a non-finite loss: {nonfinite[s]}")


if __name__ == "__main__":
    main()

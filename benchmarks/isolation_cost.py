"""What running a method apart from the truth costs: wall time of the same run in the
harness's own process, in a worker process, and in that worker under the bubblewrap
sandbox, with one trial per call (the worst case: one round trip per trial) and with the
method's own batches.

    python benchmarks/isolation_cost.py [--method enkf] [--system lorenz63] [--profile cpu]

Each run writes to a fresh temporary results folder (nothing is skipped); the model is fitted
once beforehand so the timings are of loading and reconstructing, not training. Prints a
Markdown table: seconds per run and the overhead per trial against in-process.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from pidm_bench.execution.runner import RunSpec, run
from pidm_bench.isolation import sandbox


def timed(spec: RunSpec) -> float:
    start = time.perf_counter()
    run(spec)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="enkf")
    parser.add_argument("--system", default="lorenz63")
    parser.add_argument("--profile", default="cpu")
    parser.add_argument("--trials", type=int, default=30)
    args = parser.parse_args()
    isolations = ["in-process", "process"] + (["sandbox"] if sandbox.probe()[0] else [])
    n = 2 * args.trials

    def spec(results: Path, isolation: str, batch: int | None) -> RunSpec:
        return RunSpec(
            method=args.method,
            systems=[args.system],
            trials=args.trials,
            profile=args.profile,
            results_dir=results,
            progress=False,
            isolation=isolation,
            batch_size=batch,
        )

    with tempfile.TemporaryDirectory() as tmp:
        run(spec(Path(tmp) / "warm", "in-process", None))  # fit (or load) the model once
        print(f"| isolation | batch | seconds ({n} trials) | overhead per trial (ms) |")
        print("|---|---|---|---|")
        for batch in (1, None):
            base = None
            for isolation in isolations:
                seconds = timed(spec(Path(tmp) / f"{isolation}-{batch}", isolation, batch))
                base = seconds if base is None else base
                label = "1" if batch == 1 else "method's"
                print(f"| {isolation} | {label} | {seconds:.2f} | {1000 * (seconds - base) / n:.1f} |")


if __name__ == "__main__":
    main()

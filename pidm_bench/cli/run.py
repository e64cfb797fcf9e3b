"""``pidm-bench run`` (methods on the frozen trials), ``pidm-bench sweep`` (on a grid of
observation protocols) and ``pidm-bench ablation`` (the lambda_base sweep): the run options
of ``pidm_bench.cli.arguments``, and the table of counts each prints."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tabulate import tabulate

from pidm_bench.cli.arguments import add_out, add_run_options, adopt_datasets, lambdas, run_options
from pidm_bench.core.errors import BenchError
from pidm_bench.core.kinds import FAILED
from pidm_bench.data.private import private_fingerprint, private_results_dir
from pidm_bench.data.protocols import GRID_TRIALS, GRIDS
from pidm_bench.execution.api import run_spec, writable_dir


def add_run(sub: Any) -> None:
    p = sub.add_parser(
        "run",
        help="run a method (or a comma list of methods, as one pool of tasks) on the frozen trials",
    )
    add_run_options(p)
    p.set_defaults(func=cmd_run)


def _executor(args: argparse.Namespace):
    if args.executor == "dask":
        try:
            from distributed import Client
        except ImportError:
            raise BenchError(
                "--executor dask needs dask.distributed: pip install 'pidm-bench[dask]'"
            ) from None
        if not args.scheduler:
            raise BenchError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
        return Client(args.scheduler).get_executor()
    return None


def cmd_run(args: argparse.Namespace) -> int:
    from pidm_bench.execution.api import evaluate

    adopt_datasets(args)
    methods = args.method.split(",")
    options = run_options(args)
    for method in methods:
        run_spec(method, **options)  # every argument checked before a Dask client connects
    frame = evaluate(methods, workers=args.workers, executor=_executor(args), **options)
    return _report_methods(frame.attrs["counts"], Path(frame.attrs["results"]))


def _report(counts: dict, where: Path) -> int:
    """The counts table and where the records are; exit 1 when a trial failed in this run."""
    rows = [{"system": s, **c} for s, c in counts.items()]
    print(tabulate(rows, headers="keys", tablefmt="github"))
    print(f"results in {where}")
    failed = sum(c.get(FAILED, 0) for c in counts.values())
    if failed:
        print(
            f"pidm-bench: {failed} trial attempts failed (the records' 'error' says why); "
            "a rerun retries the trials whose attempts are not used up (--retries)",
            file=sys.stderr,
        )
        return 1
    return 0


def _report_methods(by_method: dict[str, dict], where: Path) -> int:
    """``_report`` of one or several methods' counts (by method, then condition): a row per
    condition, named by its method too when there are several; ``where`` is the profile's
    results folder."""
    several = len(by_method) > 1
    counts = {(f"{m} {k}" if several else k): c for m, per in by_method.items() for k, c in per.items()}
    return _report(counts, where if several else where / next(iter(by_method)))


def add_sweep(sub: Any) -> None:
    p = sub.add_parser(
        "sweep", help=f"a method on a grid of observation protocols (ID trials, N = {GRID_TRIALS})"
    )
    add_run_options(p)
    p.add_argument("--grid", choices=list(GRIDS), default="all", help="which protocols (default all)")
    p.set_defaults(func=cmd_sweep, split="id")


def cmd_sweep(args: argparse.Namespace) -> int:
    from pidm_bench.execution.sweep import sweep

    adopt_datasets(args)
    options = {k: v for k, v in run_options(args).items() if k not in ("splits", "protocol", "trials")}
    methods = args.method.split(",")
    by_method = sweep(methods, args.grid, args.trials or GRID_TRIALS, args.workers, **options)
    by_condition = {
        method: {
            f"{system} {protocol}": c for protocol, per in by_protocol.items() for system, c in per.items()
        }
        for method, by_protocol in by_method.items()
    }
    return _report_methods(by_condition, private_results_dir(Path(args.results)) / args.profile)


def add_ablation(sub: Any) -> None:
    p = sub.add_parser("ablation", help="the lambda_base sweep (N = 5 ID trials, as the paper)")
    add_run_options(p)
    p.add_argument("--lambdas", type=lambdas, default=lambdas("0,0.5,1,2,5"))
    add_out(p)
    p.set_defaults(func=cmd_ablation, split="id", trials=5)


def cmd_ablation(args: argparse.Namespace) -> int:
    from pidm_bench.execution.runner import run_all
    from pidm_bench.render.ablation import ablation_label, render_ablation

    adopt_datasets(args)
    if private_fingerprint() is not None:  # its page would put the private scores in the leaderboard
        raise BenchError("ablation renders into --out (the leaderboard); run it on the public test set")
    out = writable_dir(Path(args.out), "--out")
    results = Path(args.results) / "ablation"
    options = {**run_options(args), "results_dir": results}
    specs = [  # one pool for every lambda: the variants share one trained network
        run_spec(
            args.method,
            **{**options, "overrides": {**options["overrides"], "lambda_base": lam}},
            label=ablation_label(args.method, lam),
        )
        for lam in args.lambdas
    ]
    by_label = run_all(specs, workers=args.workers)
    counts: dict = {}
    for lam, spec in zip(args.lambdas, specs, strict=True):
        for system, c in by_label[spec.name].items():
            counts[f"{system} lambda={lam:g}"] = c
    print(render_ablation(results, args.profile, args.method, args.lambdas, out))
    return _report(counts, results / args.profile)

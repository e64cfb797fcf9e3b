"""``pidm-bench tune --method M --system S --trials K``: one tuning study on validation
(``pidm_bench.tuning.study``), written to ``<out>/<method>-<system>.json``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pidm_bench.cli.arguments import POSITIVE_INT, add_out, add_profile
from pidm_bench.isolation.command import in_worker, run_in_worker

DEFAULT_OUT = Path("leaderboard") / "tuning"


def add_tune(sub: Any) -> None:
    p = sub.add_parser(
        "tune",
        help="tune a method's cpu profile on validation (optuna TPE, CPU-time caps per trial)",
    )
    p.add_argument("--method", required=True, help="pidm-dp, csdi, gru-ode, esn, sda or 4dvar")
    p.add_argument("--system", required=True, help="one system, e.g. lorenz63")
    p.add_argument("--trials", type=POSITIVE_INT, default=16, help="trials of the study (default 16)")
    add_out(p, default=str(DEFAULT_OUT), help=f"the study file's folder (default {DEFAULT_OUT})")
    add_profile(p, default="cpu", help="the profile the trials override")
    p.add_argument("--seed", type=int, default=0, help="the TPE sampler's seed (default 0)")
    p.set_defaults(func=cmd_tune)


def cmd_tune(args: argparse.Namespace) -> int:
    """Run the study in a worker process (the method's code never runs in this one), write
    its JSON, print the best in-cap configuration; 1 if none was."""
    if not in_worker():
        return run_in_worker(args.argv)
    from pidm_bench.tuning.study import run_study, summary_line

    result = run_study(args.method, args.system, args.trials, Path(args.out), args.profile, args.seed)
    print(summary_line(result))
    print(f"study written to {result['path']}")
    return 0 if result["best"] is not None else 1

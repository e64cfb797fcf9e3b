"""``pidm-bench scaling``: the compute-scaling study (``pidm_bench.tuning.scaling``), resumable
point by point, and its summary, table and figure (``pidm_bench.tuning.scaling_report``)
rewritten after every run."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pidm_bench.cli.arguments import TRIALS, add_out, systems
from pidm_bench.tuning.scaling import DEFAULT_METHODS, DEFAULT_OUT, DEFAULT_SPLITS, DEFAULT_SYSTEMS


def factors(text: str) -> list[int]:
    """An argparse type: a comma list of whole budget factors >= 1."""
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma list of whole numbers; e.g. --factors 1,2,4"
        ) from None
    if any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: every factor must be at least 1")
    return values


def add_scaling(sub: Any) -> None:
    p = sub.add_parser(
        "scaling",
        help="RMSE of learned methods at multiples of the cpu budget (resumable; no leaderboard change)",
    )
    methods, systems_, splits = (",".join(v) for v in (DEFAULT_METHODS, DEFAULT_SYSTEMS, DEFAULT_SPLITS))
    p.add_argument("--methods", default=methods, help=f"comma list (default {methods})")
    p.add_argument("--systems", type=systems, default=systems_, help=f"comma list (default {systems_})")
    p.add_argument("--factors", type=factors, default="1,2", help="budget factors, of 1,2,4,8 (default 1,2)")
    p.add_argument("--splits", default=splits, help=f"val and/or the test splits id, ood (default {splits})")
    p.add_argument(
        "--trials", type=TRIALS, default=30, help="trajectories per point, validation and test (default 30)"
    )
    add_out(p, default=str(DEFAULT_OUT), help=f"the study's folder (default {DEFAULT_OUT})")
    p.add_argument(
        "--profile-base", dest="profile", default="cpu", help="the profile the factors scale (default cpu)"
    )
    p.set_defaults(func=cmd_scaling)


def cmd_scaling(args: argparse.Namespace) -> int:
    """Compute the pending points, writing the summary, table and figure after each."""
    from pidm_bench.tuning.scaling import load_points, run_scaling
    from pidm_bench.tuning.scaling_report import FIGURE, SUMMARY, TABLE, write_report

    out = Path(args.out)

    def report(line: str) -> None:
        # after every point: the summary and figure of a long study can be watched
        print(line, flush=True)
        write_report(load_points(out), out, args.profile)

    study = run_scaling(
        out,
        args.methods.split(","),
        args.systems,
        args.factors,
        splits=args.splits.split(","),
        trials=args.trials,
        profile=args.profile,
        report=report,
    )
    result = write_report(load_points(out), out, args.profile)
    print(f"{len(result['points'])} points, {study.fits} networks trained in this run")
    for name in (SUMMARY, TABLE, FIGURE):
        print(f"written: {study.out / name}")
    return 0

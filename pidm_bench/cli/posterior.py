"""``pidm-bench posterior``: the reference-posterior study (``pidm_bench.execution.
posterior_study``) on the samples a run saved, written as ``posterior_reference`` under
``--out`` (``pidm_bench.render.posterior``)."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import Any

from pidm_bench.cli.arguments import (
    POSITIVE_INT,
    TRIALS,
    add_out,
    add_profile,
    add_results,
    results_in,
    systems,
)

DEFAULT_RESULTS = "leaderboard/results/posterior"


def add_posterior(sub: Any) -> None:
    p = sub.add_parser(
        "posterior",
        help="energy distance of every method's samples to the exact posterior (Lorenz-63, Rossler) "
        "(on samples saved by 'run --save-samples')",
    )
    add_results(p, default=DEFAULT_RESULTS)
    add_profile(p)
    add_out(p)
    p.add_argument(
        "--trials",
        type=TRIALS,
        default=10,
        help="the first N trials of each split, of which the non-chaotic ones are studied (default 10)",
    )
    p.add_argument(
        "--proposals",
        type=POSITIVE_INT,
        default=16384,
        help="importance proposals per reference (default 16384)",
    )
    p.add_argument(
        "--system",
        type=systems,
        default=None,
        help="comma list of systems (default lorenz63,rossler; a trial is studied where its flow stretches "
        "errors by at most 8 powers of ten)",
    )
    p.add_argument("--draws", type=POSITIVE_INT, default=1000, help="draws kept per reference (default 1000)")
    p.set_defaults(func=cmd_posterior)


def cmd_posterior(args: argparse.Namespace) -> int:
    from pidm_bench.execution.posterior_study import MAX_STRETCH_DECADES, MIN_ESS, SYSTEMS, run_study
    from pidm_bench.render.posterior import write_posterior_page

    results = results_in(args)
    summaries, distances = run_study(
        results,
        profile=args.profile,
        trials=args.trials,
        proposals=args.proposals,
        draws=args.draws,
        systems=tuple(args.system) if args.system else SYSTEMS,
    )
    command = "pidm-bench " + shlex.join(args.argv)
    for path in write_posterior_page(
        Path(args.out),
        summaries,
        distances,
        min_ess=MIN_ESS,
        max_stretch=MAX_STRETCH_DECADES,
        command=command,
    ):
        print(path)
    return 0

"""``pidm-bench checkpoints``: list the trained models shipped with the package, compare the
models trained here with them, or export the cached models as the shipped ones (the rows
come from ``pidm_bench.store.checkpoint_rows``)."""

from __future__ import annotations

import argparse
from typing import Any

from tabulate import tabulate

from pidm_bench.cli.arguments import add_profile, names
from pidm_bench.isolation.command import in_worker, run_in_worker
from pidm_bench.store.checkpoint_rows import OFFICIAL_LEARNED


def add_checkpoints(sub: Any) -> None:
    p = sub.add_parser("checkpoints", help="the trained models shipped with the package")
    p.add_argument(
        "action",
        choices=["list", "compare", "export"],
        help="list: what ships; compare: are the models in the cache (trained here) byte-identical to "
        "it; export: write the cached models as the shipped ones",
    )
    p.add_argument("--method", default=",".join(OFFICIAL_LEARNED), help="export: methods (comma list)")
    p.add_argument("--system", default="all")
    add_profile(p)
    p.set_defaults(func=cmd_checkpoints)


def cmd_checkpoints(args: argparse.Namespace) -> int:
    from pidm_bench.store.checkpoint_rows import compare_rows, export_checkpoints, shipped_rows

    if args.action == "export":
        if not in_worker():  # it builds each method: its code runs in a worker, not here
            return run_in_worker(args.argv)
        rows = export_checkpoints(names(args.method), names(args.system), args.profile)
    elif args.action == "compare":
        rows = compare_rows(args.profile)
    else:
        rows = shipped_rows(args.profile)
    print(tabulate(rows, headers="keys", tablefmt="github"))
    return 0

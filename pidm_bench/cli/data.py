"""``pidm-bench datasets`` (build, verify or describe the frozen datasets) and ``pidm-bench
protocols`` (the named observation protocols)."""

from __future__ import annotations

import argparse
from typing import Any

from tabulate import tabulate

from pidm_bench.cli.arguments import POSITIVE_INT, systems


def add_datasets(sub: Any) -> None:
    p = sub.add_parser("datasets", help="build, verify or describe the frozen datasets")
    p.add_argument("action", choices=["build", "verify", "info", "freeze-protocols"])
    p.add_argument(
        "--protocols", action="store_true", help="verify: also the derived test sets of the sweep grids"
    )
    p.add_argument("--system", default="all", help="a system, a comma list, or all")
    p.add_argument("--workers", type=POSITIVE_INT, default=2, help="processes for generation")
    p.add_argument(
        "--refreeze",
        action="store_true",
        help="build: rewrite the frozen test files and manifest of systems already built "
        "(trajectories differ between machines in their last bits, so this changes the benchmark)",
    )
    p.set_defaults(func=cmd_datasets)


def cmd_datasets(args: argparse.Namespace) -> int:
    from pidm_bench.data import build

    if args.action == "build":
        for line in build.build(systems(args.system), workers=args.workers, refreeze=args.refreeze):
            print(line)
    elif args.action == "freeze-protocols":
        print(build.freeze_protocols())
    elif args.action == "verify":
        problems = build.verify() + (build.verify_protocols() if args.protocols else [])
        for line in problems:
            print(line)
        if problems:
            return 1
        print("all dataset files match the manifest")
    else:
        print(tabulate(build.info(), headers="keys", tablefmt="github"))
    return 0


def add_protocols(sub: Any) -> None:
    p = sub.add_parser("protocols", help="the named observation protocols and what each observes")
    p.set_defaults(func=cmd_protocols)


def cmd_protocols(args: argparse.Namespace) -> int:
    from pidm_bench.execution.sweep import protocol_rows

    print(tabulate(protocol_rows(), headers="keys", tablefmt="github"))
    return 0

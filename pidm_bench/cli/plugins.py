"""``pidm-bench list`` (the registered methods) and ``pidm-bench check-plugin`` (a method's
conformance check)."""

from __future__ import annotations

import argparse
from typing import Any

from tabulate import tabulate

from pidm_bench.cli.arguments import SECONDS, add_isolation_options, add_profile, isolation
from pidm_bench.execution.conformance import DEFAULT_TIMEOUT_S


def add_list(sub: Any) -> None:
    p = sub.add_parser("list", help="registered methods (each imported in a worker process, not in this one)")
    p.set_defaults(func=cmd_list)


def cmd_list(args: argparse.Namespace) -> int:
    from pidm_bench.core.registry import registry
    from pidm_bench.isolation.listing import method_capabilities

    entries = registry()  # metadata only: no plugin's code runs in this process
    capabilities = method_capabilities(list(entries))
    rows = []
    for name, entry in entries.items():
        rows.append(
            {
                "method": name,
                "capabilities": capabilities[name][:90],
                "source": entry.distribution,
                "version": entry.version,
                "target": entry.target,
            }
        )
    print(tabulate(rows, headers="keys", tablefmt="github"))
    return 0


def add_check_plugin(sub: Any) -> None:
    p = sub.add_parser("check-plugin", help="conformance check of a method")
    p.add_argument("method")
    p.add_argument("--system", default="lorenz63")
    add_profile(p, default="smoke")
    p.add_argument("--timeout", type=SECONDS, default=DEFAULT_TIMEOUT_S, help="limit of every call, seconds")
    add_isolation_options(p)
    p.set_defaults(func=cmd_check_plugin, isolation=None)


def cmd_check_plugin(args: argparse.Namespace) -> int:
    from pidm_bench.execution.conformance import check_plugin

    problems, notes = check_plugin(args.method, args.system, args.profile, args.timeout, isolation(args))
    for line in notes:
        print(f"ok   {line}")
    for line in problems:
        print(f"FAIL {line}")
    print(f"{args.method}: {'conforms' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if problems else 0

"""The ``pidm-bench`` command line (``main``, the console script and ``python -m
pidm_bench``).

The argument types and options the commands share are in ``arguments``; each group of
commands is a module that adds its subparsers and holds their ``cmd_*`` handlers:

* ``data``: ``datasets``, ``protocols``;
* ``plugins``: ``list``, ``check-plugin``;
* ``run``: ``run``, ``sweep``, ``ablation``;
* ``render``: ``leaderboard``, ``tables``, ``compare-paper``, ``dynamics``;
* ``submission``: ``bundle``, ``merge``;
* ``checkpoints``: ``checkpoints``;
* ``tune``: ``tune``;
* ``calibrate``: ``calibrate``;
* ``scaling``: ``scaling``;
* ``posterior``: ``posterior``.

Imports go one way: this module imports the command modules, they import ``arguments`` and
the layers below (execution, rendering, the store ...), and no command module names
another or this one. Nothing else in the package imports the command line but
``pidm_bench.__main__``.
"""

from __future__ import annotations

import argparse
import sys

from pidm_bench import __version__
from pidm_bench.cli import (
    calibrate,
    checkpoints,
    data,
    plugins,
    posterior,
    render,
    run,
    scaling,
    submission,
    tune,
)
from pidm_bench.cli.arguments import Parser
from pidm_bench.core.errors import BenchError

DESCRIPTION = "The ``pidm-bench`` command line."

# the subcommands, in the order ``pidm-bench --help`` lists them
SUBCOMMANDS = (
    data.add_datasets,
    plugins.add_list,
    run.add_run,
    run.add_sweep,
    data.add_protocols,
    run.add_ablation,
    render.add_leaderboard,
    render.add_tables,
    render.add_compare_paper,
    submission.add_bundle,
    submission.add_verify,
    submission.add_merge,
    checkpoints.add_checkpoints,
    render.add_dynamics,
    plugins.add_check_plugin,
    tune.add_tune,
    calibrate.add_calibrate,
    scaling.add_scaling,
    posterior.add_posterior,
)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="pidm-bench", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"pidm-bench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # what a command that runs itself in a worker starts it with
    try:
        return args.func(args)
    except BenchError as exc:
        print(f"pidm-bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pidm-bench: interrupted; finished trials are saved, rerun to resume", file=sys.stderr)
        return 130

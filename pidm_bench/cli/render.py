"""The commands that render records into pages: ``pidm-bench leaderboard``, ``tables`` and
``compare-paper`` (each also rewrites the folder's index), and ``pidm-bench dynamics`` (the
dynamics cards of the test trajectories)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pidm_bench.cli.arguments import POSITIVE_INT, add_out, add_profile, add_results, results_in, systems
from pidm_bench.execution.api import writable_dir
from pidm_bench.render.formats import write_index


def _add_page_parser(sub: Any, name: str, func: Any, help: str) -> argparse.ArgumentParser:
    """A command that renders the records of ``--results`` at ``--profile`` into ``--out``."""
    p = sub.add_parser(name, help=help)
    add_results(p)
    add_profile(p)
    add_out(p)
    p.add_argument(
        "--require-clean",
        action="store_true",
        help="refuse records made from a tree with uncommitted changes (the official render)",
    )
    p.set_defaults(func=func)
    return p


def _print_with_index(paths: list[Path], out: str) -> int:
    """Rewrite the index of ``out``, then print every file written."""
    paths.append(write_index(Path(out)))
    print("\n".join(str(p) for p in paths))
    return 0


def add_leaderboard(sub: Any) -> None:
    p = _add_page_parser(sub, "leaderboard", cmd_leaderboard, "every method on every condition")
    p.add_argument("--reference", default="pidm-dp", help="method the Wilcoxon tests compare against")


def cmd_leaderboard(args: argparse.Namespace) -> int:
    from pidm_bench.render.publish import write_leaderboard

    out = writable_dir(Path(args.out), "--out")
    paths = write_leaderboard(results_in(args), args.profile, out, args.reference, args.require_clean)
    return _print_with_index(paths, args.out)


def add_tables(sub: Any) -> None:
    _add_page_parser(sub, "tables", cmd_tables, "the paper's tables from our results")


def cmd_tables(args: argparse.Namespace) -> int:
    from pidm_bench.render.tables import write_tables

    out = writable_dir(Path(args.out), "--out")
    paths = write_tables(results_in(args), args.profile, out, args.require_clean)
    return _print_with_index(paths, args.out)


def add_compare_paper(sub: Any) -> None:
    _add_page_parser(sub, "compare-paper", cmd_compare_paper, "the paper's numbers beside ours")


def cmd_compare_paper(args: argparse.Namespace) -> int:
    from pidm_bench.render.reproduction import write_reproduction

    out = writable_dir(Path(args.out), "--out")
    paths = write_reproduction(results_in(args), args.profile, out, args.require_clean)
    return _print_with_index(paths, args.out)


def add_dynamics(sub: Any) -> None:
    p = sub.add_parser(
        "dynamics", help="dynamics cards: Lyapunov spectra (QR method) and regimes of every test trajectory"
    )
    p.add_argument("--system", default="all")
    add_out(p, help="cards go to OUT/dynamics/<system>.{json,md}")
    p.add_argument("--workers", type=POSITIVE_INT, default=1, help="systems computed in parallel processes")
    p.set_defaults(func=cmd_dynamics)


def cmd_dynamics(args: argparse.Namespace) -> int:
    from pidm_bench.execution.dynamics import write_dynamics_cards

    chosen = systems(args.system)
    paths = write_dynamics_cards(writable_dir(Path(args.out), "--out"), chosen, args.workers)
    print("\n".join(str(p) for p in paths))
    return 0

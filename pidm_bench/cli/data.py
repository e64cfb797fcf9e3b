"""``pidm-bench datasets`` (build, verify or describe the frozen datasets; build a private
test set from a key and summarise a method's scores there) and ``pidm-bench
protocols`` (the named observation protocols)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from tabulate import tabulate

from pidm_bench.cli.arguments import POSITIVE_INT, add_profile, add_results, results_in, systems
from pidm_bench.core.errors import BenchError


def add_datasets(sub: Any) -> None:
    p = sub.add_parser("datasets", help="build, verify or describe the frozen datasets")
    p.add_argument(
        "action",
        choices=["build", "verify", "info", "freeze-protocols", "regimes", "private", "private-summary"],
        help="regimes: the Lyapunov-spectrum regime of every frozen test trajectory into the "
        "frozen regimes table (a premise system's build writes its own rows)",
    )
    p.add_argument(
        "--protocols", action="store_true", help="verify: also the derived test sets of the sweep grids"
    )
    p.add_argument(
        "--system",
        default="all",
        help="a system, a comma list, all (the paper's five) or premise (the three where the "
        "paper's premises hold)",
    )
    p.add_argument("--workers", type=POSITIVE_INT, default=2, help="processes for generation")
    p.add_argument(
        "--refreeze",
        action="store_true",
        help="build: rewrite the frozen test files and manifest of systems already built "
        "(trajectories differ between machines in their last bits, so this changes the benchmark)",
    )
    p.add_argument(
        "--from-cards",
        default=None,
        metavar="DIR",
        help="regimes: take the trials' spectra from the dynamics cards under DIR (DIR/dynamics/"
        "<system>.json, written on the frozen files under the current settings) instead of "
        "integrating them again",
    )
    p.add_argument("--key", default=None, metavar="KEYFILE", help="private: the file holding the secret key")
    p.add_argument(
        "--out",
        default=None,
        metavar="PATH",
        help="private: the folder to write the private set to; private-summary: a file for the table too",
    )
    p.add_argument(
        "--datasets", default=None, metavar="DIR", help="private-summary: the private set's folder"
    )
    add_results(p)
    add_profile(p, help="private-summary: the profile of the records compared")
    p.set_defaults(func=cmd_datasets)


def cmd_datasets(args: argparse.Namespace) -> int:
    from pidm_bench.data import build

    if args.action in ("private", "private-summary"):
        return _private(args)
    if args.action == "build":
        for line in build.build(systems(args.system), workers=args.workers, refreeze=args.refreeze):
            print(line)
    elif args.action == "freeze-protocols":
        print(build.freeze_protocols())
    elif args.action == "regimes":
        lines = (
            _regimes_from_cards(Path(args.from_cards), systems(args.system))
            if args.from_cards
            else build.freeze_regimes(systems(args.system))
        )
        for line in lines:
            print(line)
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


def _regimes_from_cards(out_dir: Path, names: list[str]) -> list[str]:
    """``datasets regimes --from-cards DIR``: each system's rows from its card."""
    from collections import Counter

    from pidm_bench.data.regimes import write_regimes
    from pidm_bench.science.dynamics import SETTINGS
    from pidm_bench.store.card_regimes import rows_from_card

    lines = []
    for name in names:
        rows = rows_from_card(out_dir, name)
        write_regimes(rows, {name: SETTINGS[name]}, source=f"the trials of its dynamics card in {out_dir}")
        counts = {s: dict(Counter(r.label for r in rows if r.split == s)) for s in ("id", "ood")}
        lines.append(f"{name}: regimes from its card {counts}")
    return lines


def _private(args: argparse.Namespace) -> int:
    """``datasets private`` (build a private test set from a key) and ``datasets
    private-summary`` (its mean RMSE against the public one's)."""
    from pidm_bench.data.private import build_private, private_fingerprint, read_key
    from pidm_bench.render.private import private_summary, summary_markdown

    if args.action == "private":
        if args.key is None or args.out is None:
            raise BenchError(
                "datasets private needs --key KEYFILE and --out DIR (a folder of your own, never committed)"
            )
        key = read_key(Path(args.key))
        for line in build_private(key, Path(args.out), systems(args.system), workers=args.workers):
            print(line)
        return 0
    if args.datasets is None:
        raise BenchError("datasets private-summary needs --datasets DIR, the private set's folder")
    datasets = Path(args.datasets)
    summary = private_summary(results_in(args), datasets=datasets, profile=args.profile)
    text = summary_markdown(summary, fingerprint=str(private_fingerprint(datasets)))
    if args.out:
        Path(args.out).write_text(text)
    print(text, end="")
    return 0


def add_protocols(sub: Any) -> None:
    p = sub.add_parser("protocols", help="the named observation protocols and what each observes")
    p.set_defaults(func=cmd_protocols)


def cmd_protocols(args: argparse.Namespace) -> int:
    from pidm_bench.execution.sweep import protocol_rows

    print(tabulate(protocol_rows(), headers="keys", tablefmt="github"))
    return 0

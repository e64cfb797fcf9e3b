"""``pidm-bench bundle`` (a method's records and provenance packed into one file to submit)
and ``pidm-bench merge`` (a bundle validated and added to a leaderboard's results)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pidm_bench.cli.arguments import add_out, add_profile, add_results, results_in
from pidm_bench.core.errors import BenchError
from pidm_bench.execution.api import writable_dir


def add_bundle(sub: Any) -> None:
    p = sub.add_parser("bundle", help="pack a method's records and provenance into one file to submit")
    p.add_argument("--method", required=True)
    add_results(p)
    add_profile(p)
    add_out(p, default=None, help="bundle file (default METHOD-PROFILE.pidm-bundle.jsonl.gz)")
    p.set_defaults(func=cmd_bundle)


def cmd_bundle(args: argparse.Namespace) -> int:
    from pidm_bench.store.submission import bundle

    out = Path(args.out or f"{args.method}-{args.profile}.pidm-bundle.jsonl.gz")
    path, n = bundle(results_in(args), args.profile, args.method, out)
    print(f"{path}: {n} records of {args.method} ({args.profile})")
    print(f"check it with: pidm-bench merge {path} --dry-run")
    return 0


def add_merge(sub: Any) -> None:
    p = sub.add_parser("merge", help="validate a bundle and add it to a leaderboard's results")
    p.add_argument("bundle")
    add_results(p, default="leaderboard/results")
    p.add_argument("--dry-run", action="store_true", help="only validate")
    p.add_argument(
        "--self-reported",
        action="store_true",
        help="admit the bundle unverified: every merged record is marked self-reported on every page",
    )
    p.set_defaults(func=cmd_merge)


def cmd_merge(args: argparse.Namespace) -> int:
    from pidm_bench.store.record_schema import SELF_REPORTED
    from pidm_bench.store.submission import bundle_problems, merge, read_bundle

    target = writable_dir(Path(args.results), "--results")
    if args.dry_run:
        header, raw, sha256 = read_bundle(Path(args.bundle))
        _, problems = bundle_problems(header, raw, target, sha256)
        for line in problems:
            print(f"FAIL {line}")
        print(f"{args.bundle}: {'valid' if not problems else f'{len(problems)} problem(s)'}")
        return 1 if problems else 0
    if not args.self_reported:
        raise BenchError(
            f"{args.bundle} is not verified (pidm-bench verify is not there yet); merge it with "
            "--self-reported to admit it marked self-reported"
        )
    written = merge(Path(args.bundle), target, verification=SELF_REPORTED)
    print(f"{args.bundle}: valid; {written} records added to {target}, marked {SELF_REPORTED}")
    return 0

"""``pidm-bench bundle`` (a method's records, provenance and saved reconstructions packed
into one file to submit), ``pidm-bench verify`` (a bundle's scores recomputed against the
truth, into a report) and ``pidm-bench merge`` (a bundle validated and added to a
leaderboard's results, as verified by a passing report or marked self-reported)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from pidm_bench.cli.arguments import COUNT, add_out, add_profile, add_results, results_in
from pidm_bench.core.errors import BenchError
from pidm_bench.execution.api import writable_dir
from pidm_bench.execution.rerun import RERUN_TRIALS


def add_bundle(sub: Any) -> None:
    p = sub.add_parser("bundle", help="pack a method's records and provenance into one file to submit")
    p.add_argument("--method", required=True)
    add_results(p)
    add_profile(p)
    add_out(p, default=None, help="bundle file (default METHOD-PROFILE.pidm-bundle.jsonl.gz)")
    p.add_argument(
        "--distribution",
        default=None,
        metavar="WHEEL",
        help="the wheel of the method's package (pip wheel --no-deps PLUGIN): verify installs it to "
        "rerun trials",
    )
    p.set_defaults(func=cmd_bundle)


def cmd_bundle(args: argparse.Namespace) -> int:
    from pidm_bench.store.submission import bundle

    out = Path(args.out or f"{args.method}-{args.profile}.pidm-bundle.jsonl.gz")
    wheel = Path(args.distribution) if args.distribution else None
    path, n, saved = bundle(results_in(args), args.profile, args.method, out, distribution=wheel)
    carried = (
        f", its wheel {wheel.name}" if wheel else ", no wheel (verify reruns the method as installed there)"
    )
    print(f"{path}: {n} records of {args.method} ({args.profile}), {saved} saved reconstructions{carried}")
    if not saved:
        print(
            "without reconstructions it cannot be verified, only merged self-reported; rerun with "
            "'pidm-bench run --save-reconstructions' to make it verifiable"
        )
    print(f"check it with: pidm-bench merge {path} --dry-run; verify it with: pidm-bench verify {path}")
    return 0


def add_verify(sub: Any) -> None:
    p = sub.add_parser(
        "verify",
        help="rescore a bundle's reconstructions against the truth, rerun a sample of its trials here; "
        "write its verification report",
    )
    p.add_argument("bundle")
    add_out(p, default=None, help="folder of the report (default: beside the bundle)")
    p.add_argument(
        "--rerun",
        type=COUNT,
        default=RERUN_TRIALS,
        metavar="K",
        help=f"trials per condition rerun here, a sample seeded by the bundle (default {RERUN_TRIALS}; "
        "0: none)",
    )
    p.add_argument("--full", action="store_true", help="rerun every submitted trial")
    p.add_argument(
        "--private",
        default=None,
        metavar="DIR",
        help="a private test set (pidm-bench datasets private): run the method on it and report the "
        "ratio private/public",
    )
    p.set_defaults(func=cmd_verify)


def _private_set(folder: str) -> Path:
    """``--private DIR`` checked: a private test set's folder, or a one-line error."""
    from pidm_bench.data.private import private_fingerprint

    path = Path(folder).resolve()
    if private_fingerprint(path) is None:
        raise BenchError(
            f"--private {folder} is not a private test set; build one with "
            f"'pidm-bench datasets private --key KEYFILE --out {folder}'"
        )
    return path


def cmd_verify(args: argparse.Namespace) -> int:
    from pidm_bench.execution.verify import verify

    out = writable_dir(Path(args.out), "--out") if args.out else None
    private = _private_set(args.private) if args.private else None
    path, report = verify(
        Path(args.bundle), out=out, rerun=None if args.full else args.rerun, private=private
    )
    for name, entry in report["conditions"].items():
        rerun = entry.get("rerun") or {}
        detail = (
            entry.get("first_missing")
            or entry.get("first_difference")
            or rerun.get("first_difference")
            or rerun.get("why")
            or (f"rerun trials {rerun['trials']} ({rerun['isolation']})" if rerun else "")
        )
        print(f"{entry['status']:<10} {name} ({entry['scored_trials']} scored trials) {detail}".rstrip())
        if (held := entry.get("private")) and held["n"]:
            print(
                f"{'':<10} private: mean {held['private_mean']:.4g} on {held['n']} trials, public "
                f"{held['public_mean']:.4g}, ratio {held['ratio']:.3f} "
                f"[{held['ci'][0]:.3f}, {held['ci'][1]:.3f}]"
            )
    print(
        f"{path}: {'passed' if report['passed'] else 'not passed'} (bundle sha256 {report['bundle_sha256']})"
    )
    return 0 if report["passed"] else 1


def add_merge(sub: Any) -> None:
    p = sub.add_parser("merge", help="validate a bundle and add it to a leaderboard's results")
    p.add_argument("bundle")
    add_results(p, default="leaderboard/results")
    p.add_argument("--dry-run", action="store_true", help="only validate")
    p.add_argument(
        "--report",
        default=None,
        help="the bundle's passing verification report (default: the one verify wrote beside it)",
    )
    p.add_argument(
        "--self-reported",
        action="store_true",
        help="admit the bundle unverified: every merged record is marked self-reported on every page",
    )
    p.set_defaults(func=cmd_merge)


def cmd_merge(args: argparse.Namespace) -> int:
    from pidm_bench.execution.verify import passing_report, report_path
    from pidm_bench.store.record_schema import SELF_REPORTED, VERIFIED
    from pidm_bench.store.submission import bundle_problems, merge, read_bundle

    target = writable_dir(Path(args.results), "--results")
    if args.dry_run:
        header, raw, _, sha256, _ = read_bundle(Path(args.bundle))
        _, problems = bundle_problems(header, raw, target, sha256)
        for line in problems:
            print(f"FAIL {line}")
        print(f"{args.bundle}: {'valid' if not problems else f'{len(problems)} problem(s)'}")
        return 1 if problems else 0
    if args.self_reported:
        written = merge(Path(args.bundle), target, verification=SELF_REPORTED)
        print(f"{args.bundle}: valid; {written} records added to {target}, marked {SELF_REPORTED}")
        return 0
    report = Path(args.report) if args.report else report_path(Path(args.bundle))
    if not args.report and not report.exists():
        raise BenchError(
            f"{args.bundle} is not verified: no report at {report}; run 'pidm-bench verify {args.bundle}' "
            "first, or merge it with --self-reported to admit it marked self-reported"
        )
    verified = passing_report(report, read_bundle(Path(args.bundle)).sha256)
    written = merge(Path(args.bundle), target, verification=VERIFIED, verified_sha256=verified)
    print(f"{args.bundle}: valid; {written} records added to {target}, marked {VERIFIED} by {report}")
    return 0

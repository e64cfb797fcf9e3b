"""``pidm-bench calibrate``: the data-assimilation methods on published twin experiments
(the cases registered in ``pidm_bench.calibration``), each against its literature value
with a pass band, as a table (ours, published, band, pass or fail); ``--out FILE.md``
writes it, ``--quick`` runs the shortened versions, ``--case PREFIX`` chooses cases."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tabulate import tabulate

from pidm_bench.execution.calibration import CalibrationResult


def add_calibrate(sub: Any) -> None:
    p = sub.add_parser("calibrate", help="the data-assimilation methods against published twin experiments")
    p.add_argument("--quick", action="store_true", help="shortened runs (seconds each), with wider bands")
    p.add_argument(
        "--case", action="append", metavar="PREFIX", help="only the cases whose name starts so (repeatable)"
    )
    p.add_argument("--out", metavar="FILE.md", help="also write the table, in Markdown, to this file")
    p.add_argument("--list", action="store_true", help="list the cases and their sources, run nothing")
    p.set_defaults(func=cmd_calibrate)


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _verdict(result: CalibrationResult) -> str:
    if result.passed is None:
        return "not run"
    return "pass" if result.passed else "FAIL"


def result_rows(results: list[CalibrationResult]) -> list[dict[str, str]]:
    """One table row per case."""
    return [
        {
            "case": r.case.name,
            "experiment": r.case.experiment,
            "method": r.case.method,
            "metric": r.case.metric,
            "ours": _fmt(r.score),
            "published": _fmt(r.case.published),
            "band": f"{r.band[0]:.2f}-{r.band[1]:.2f}",
            "result": _verdict(r),
            "CPU s": f"{r.seconds:.1f}",
            "note": r.error or r.case.note,
        }
        for r in results
    ]


def calibration_table(results: list[CalibrationResult], quick: bool) -> str:
    """The Markdown page: a heading, the command that made it, the table, the sources."""
    kind = "quick, shortened" if quick else "full"
    command = "python -m pidm_bench calibrate --quick" if quick else "bash benchmarks/calibrate_full.sh"
    head = f"# Calibration against published twin experiments ({kind} runs)\n\nMade by `{command}`."
    sources = "\n".join(f"- {r.case.name}: {r.case.source}" for r in results)
    table = tabulate(result_rows(results), headers="keys", tablefmt="github")
    return f"{head}\n\n{table}\n\nSources:\n\n{sources}\n"


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Run the chosen cases, print (and write) the table; 1 if any case failed."""
    from pidm_bench.core.calibration import select_cases
    from pidm_bench.execution.calibration import run_cases

    cases = select_cases(args.case)
    if args.list:
        rows = [
            {"case": c.name, "method": c.method, "published": _fmt(c.published), "source": c.source}
            for c in cases
        ]
        print(tabulate(rows, headers="keys", tablefmt="github"))
        return 0

    def report(result: CalibrationResult) -> None:
        print(f"{result.case.name}: {_fmt(result.score)} ({_verdict(result)})", file=sys.stderr, flush=True)

    results = run_cases(cases, args.quick, report)
    page = calibration_table(results, args.quick)
    print(page)
    if args.out:
        Path(args.out).write_text(page)
        print(f"written to {args.out}", file=sys.stderr)
    return 1 if any(r.passed is False for r in results) else 0

"""Running calibration cases (``pidm_bench.core.calibration``): each case's score, the
band it is held to, whether it passed, and what it cost."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pidm_bench.core.calibration import CalibrationCase


@dataclass(frozen=True)
class CalibrationResult:
    """A case's ``score`` (None: not run, or it failed with ``error``), the ``band`` it was
    held to, ``passed`` (None: not run), and its CPU ``seconds``."""

    case: CalibrationCase
    score: float | None
    band: tuple[float, float]
    passed: bool | None
    seconds: float
    error: str = ""


def run_case(case: CalibrationCase, quick: bool) -> CalibrationResult:
    """Run one case, shortened with ``quick``; a run that raises fails with its message."""
    band = case.band_for(quick)
    if case.run is None:
        return CalibrationResult(case, None, band, None, 0.0)
    start = time.process_time()
    try:
        score = float(case.run(quick))
    except Exception as exc:  # a case's failure is its row's result, not the command's
        return CalibrationResult(
            case, None, band, False, time.process_time() - start, f"{type(exc).__name__}: {exc}"
        )
    passed = math.isfinite(score) and band[0] <= score <= band[1]
    return CalibrationResult(case, score, band, passed, time.process_time() - start)


def run_cases(
    cases: Sequence[CalibrationCase], quick: bool, report: Callable[[CalibrationResult], None] | None = None
) -> list[CalibrationResult]:
    """Every case in order; ``report`` sees each result as it comes."""
    results = []
    for case in cases:
        result = run_case(case, quick)
        if report is not None:
            report(result)
        results.append(result)
    return results

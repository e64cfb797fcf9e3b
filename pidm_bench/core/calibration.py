"""Calibration cases: a data-assimilation method on a published twin experiment, with the
literature's score and a pass band, and the lazy registry that finds them.

A case is a small declarative object plus a run function; the files that declare them
(one per twin experiment, DAPPER's style) sit beside the methods they run and register a
sequence of cases in the ``pidm_bench.calibration`` entry-point group, as methods register
in ``pidm_bench.methods``: the harness runs them (``pidm-bench calibrate``) without
importing a method's internals, and a plugin can bring its own cases.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from importlib.metadata import entry_points

from pidm_bench.core.errors import BenchError, UnknownNameError

GROUP = "pidm_bench.calibration"


@dataclass(frozen=True)
class CalibrationCase:
    """``name`` (unique, e.g. 'sakov2012-l63/ienks-n10'); ``experiment`` and ``method``
    say what runs in words; ``metric`` what is scored (e.g. 'rmse.a'); ``published`` the
    literature's value (None where it gives none) and ``source`` where it is; ``band``
    (low, high) the pass interval of the full run and ``quick_band`` that of the shortened
    run (default the same); ``run(quick)`` returns the score; ``note`` says what differs
    from the source or why the band is what it is; a case with ``run`` None is listed as
    not run, ``note`` saying why."""

    name: str
    experiment: str
    method: str
    metric: str
    published: float | None
    source: str
    band: tuple[float, float]
    run: Callable[[bool], float] | None
    quick_band: tuple[float, float] | None = None
    note: str = ""

    def band_for(self, quick: bool) -> tuple[float, float]:
        return self.quick_band if quick and self.quick_band is not None else self.band


class CalibrationError(BenchError):
    """A calibration file that does not load or declares something that is not a case."""


@cache
def calibration_cases() -> dict[str, CalibrationCase]:
    """Every registered case by name, in registration order within each file."""
    found: dict[str, CalibrationCase] = {}
    for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name):
        try:
            cases: Sequence[CalibrationCase] = ep.load()
        except Exception as exc:  # a plugin's import can fail in any way
            raise CalibrationError(
                f"calibration file {ep.name!r} ({ep.value}) does not import: {exc}"
            ) from exc
        for case in cases:
            if not isinstance(case, CalibrationCase):
                raise CalibrationError(
                    f"calibration file {ep.name!r} declares {case!r}, not a CalibrationCase"
                )
            if case.name in found:
                raise CalibrationError(f"calibration case {case.name!r} is declared twice; rename one")
            found[case.name] = case
    return found


def select_cases(patterns: Sequence[str] | None = None) -> list[CalibrationCase]:
    """The cases whose name starts with one of ``patterns`` (all without); a pattern that
    matches nothing is an UnknownNameError listing the cases."""
    cases = calibration_cases()
    if not patterns:
        return list(cases.values())
    chosen: list[CalibrationCase] = []
    for pattern in patterns:
        matched = [c for name, c in cases.items() if name.startswith(pattern)]
        if not matched:
            raise UnknownNameError("calibration case", pattern, list(cases))
        chosen.extend(c for c in matched if c not in chosen)
    return chosen

"""``pidm-bench calibrate``: the registry of published twin experiments (every case states
its source and a band that holds its published value), the pass/fail/not-run logic, the
shortened Lorenz-96 cases against their bands, the command's table and file, and a bad
argument's one-line error. The shortened Lorenz-63 cases run in tests/test_ienks.py."""

from __future__ import annotations

import pytest

from pidm_bench.cli import main
from pidm_bench.core.calibration import CalibrationCase, calibration_cases, select_cases
from pidm_bench.core.errors import UnknownNameError
from pidm_bench.execution.calibration import run_case

PUBLISHED = {
    "sakov2012-l63/enkf-n10": 0.65,
    "sakov2012-l63/ienks-n10": 0.31,
    "bocquet2012-l63/ienks-n10": 0.22,
    "sakov2008-l96/enkf-n40": 0.22,
    "sakov2008-l96/denkf-n40": 0.18,
    "bocquet-sakov2013-l96/ienks-lag4": 0.31,
    "bocquet-sakov2013-l96/forcing": None,
    "bocquet-sakov2013-l96/4dvar-lag1": 0.46,
    "bocquet-sakov2013-l96/4dvar-lag2": 0.39,
    "bocquet-sakov2013-l96/4dvar-lag4": 0.37,
}


def test_the_registry_holds_the_published_cases_each_with_a_source_and_a_band_around_it():
    cases = calibration_cases()
    assert {name: cases[name].published for name in PUBLISHED} == PUBLISHED
    for case in cases.values():
        assert case.source and case.band[0] < case.band[1]
        for quick in (False, True):
            low, high = case.band_for(quick)
            if case.published is not None:
                assert low < case.published < high, case.name
        assert case.run is not None or case.note.startswith("not run"), case.name


def test_cases_are_chosen_by_prefix_and_an_unknown_one_is_named():
    assert [c.name for c in select_cases(["sakov2012-l63/"])] == [
        "sakov2012-l63/enkf-n10",
        "sakov2012-l63/ienks-n10",
    ]
    with pytest.raises(UnknownNameError, match="calibration case 'nope'"):
        select_cases(["nope"])


def _case(run, band=(1.0, 2.0), quick_band=None) -> CalibrationCase:
    return CalibrationCase("x/y", "exp", "m", "rmse.a", 1.5, "src", band, run, quick_band)


def test_a_case_passes_inside_its_band_fails_outside_or_on_error_and_may_be_not_run():
    assert run_case(_case(lambda quick: 1.2), quick=False).passed is True
    assert run_case(_case(lambda quick: 2.5), quick=False).passed is False
    assert run_case(_case(lambda quick: float("nan")), quick=False).passed is False
    wide = _case(lambda quick: 2.5, quick_band=(1.0, 3.0))
    assert run_case(wide, quick=True).passed is True and run_case(wide, quick=False).passed is False

    def broken(quick):
        raise FloatingPointError("blew up")

    failed = run_case(_case(broken), quick=True)
    assert failed.passed is False and failed.score is None and "blew up" in failed.error
    skipped = run_case(_case(None), quick=True)
    assert skipped.passed is None and skipped.score is None


@pytest.mark.parametrize(
    "name",
    [
        "sakov2008-l96/enkf-n40",
        "sakov2008-l96/denkf-n40",
        "bocquet-sakov2013-l96/ienks-lag4",
        "bocquet-sakov2013-l96/forcing",
    ],
)
def test_shortened_lorenz96_cases_fall_in_their_bands(name):
    """Quick runs: EnKF 0.218 (published 0.22), DEnKF 0.187 (0.18), iEnKS lag 4 0.290
    (0.31), forcing error 0.007 (converged on 8 from the first guess 7)."""
    result = run_case(calibration_cases()[name], quick=True)
    assert result.passed, result


def test_the_command_prints_and_writes_the_table(tmp_path, capsys):
    out = tmp_path / "calibration.md"
    argv = [
        "calibrate",
        "--quick",
        "--case",
        "bocquet-sakov2013-l96/forcing",
        "--case",
        "sakov2008-l96/denkf",
    ]
    assert main([*argv, "--out", str(out)]) == 0
    page = out.read_text()
    assert capsys.readouterr().out.startswith(page)
    rows = {line.split("|")[1].strip(): line for line in page.splitlines() if line.startswith("| ")}
    assert list(rows) == ["case", "bocquet-sakov2013-l96/forcing", "sakov2008-l96/denkf-n40"]
    header = [c.strip() for c in rows["case"].split("|")[1:-1]]
    assert header[:8] == ["case", "experiment", "method", "metric", "ours", "published", "band", "result"]
    forcing = [c.strip() for c in rows["bocquet-sakov2013-l96/forcing"].split("|")[1:-1]]
    assert forcing[7] == "pass" and float(forcing[4]) < 0.1 and forcing[5] == "-"
    denkf = [c.strip() for c in rows["sakov2008-l96/denkf-n40"].split("|")[1:-1]]
    assert denkf[5:8] == ["0.180", "0.14-0.23", "pass"] and 0.14 < float(denkf[4]) < 0.23
    assert page.startswith("# Calibration") and "`python -m pidm_bench calibrate --quick`" in page
    assert "Sources:" in page and "param_estim.py" in page


def test_a_failed_case_makes_the_command_fail(monkeypatch, capsys):
    failing = _case(lambda quick: 9.0)
    monkeypatch.setattr("pidm_bench.core.calibration.select_cases", lambda patterns: [failing])
    assert main(["calibrate", "--quick"]) == 1
    assert "| FAIL" in capsys.readouterr().out


def test_an_unknown_case_is_a_one_line_error(capsys):
    assert main(["calibrate", "--case", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pidm-bench: error: unknown calibration case 'nope'; valid")

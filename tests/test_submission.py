"""Submission bundles are verified, never believed: a genuine bundle merges once, marked
self-reported, or verified by a passing report of ``pidm-bench verify`` for its sha256; every
forged one (built here from the genuine one) is refused with one line and leaves the target
folder byte-identical, and one whose scores its reconstructions do not give is reported."""

from __future__ import annotations

import copy
import functools
import gzip
import json
import shutil
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from pidm_bench.cli import main
from pidm_bench.data.api import load_test_set
from pidm_bench.execution.condition import score_reconstruction
from pidm_bench.execution.rerun import RERUN_TRIALS, isolation_here
from pidm_bench.execution.verify import report_path
from pidm_bench.isolation import sandbox
from pidm_bench.render.aggregate import condition_stats
from pidm_bench.render.leaderboard import condition_rows, leaderboard_notes, summary_rows
from pidm_bench.store import submission
from pidm_bench.store.results import load_records

REPO = Path(__file__).resolve().parents[1]
# verification passes only on a sandboxed rerun
needs_bwrap = pytest.mark.skipif(not sandbox.probe()[0], reason="bubblewrap does not run here")

# one worker runs this module: its costly fixtures are built once (pytest-xdist loadgroup)
pytestmark = pytest.mark.xdist_group("submission")


def _items(bundle: Path) -> list[dict]:
    return copy.deepcopy(_parsed(bundle))


@functools.cache
def _parsed(bundle: Path) -> list[dict]:
    """A bundle's lines, read once (the genuine bundle is about 42 MB of JSON)."""
    with gzip.open(bundle, "rt") as f:
        return [json.loads(line) for line in f]


def _lines(bundle: Path) -> tuple[dict, list[dict]]:
    """The header and records of a bundle (without its reconstruction lines)."""
    items = _items(bundle)
    return items[0], [i for i in items[1:] if submission.RECONSTRUCTION not in i]


def _saved(bundle: Path) -> list[dict]:
    """The reconstruction lines of a bundle."""
    return [i for i in _items(bundle)[1:] if submission.RECONSTRUCTION in i]


def _write(path: Path, header: dict, records: list[dict], saved: list[dict] = ()) -> Path:
    with gzip.open(path, "wt") as f:
        f.write("".join(json.dumps(i) + "\n" for i in (header, *records, *saved)))
    return path


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _merge(bundle: Path, target: Path, *extra: str) -> int:
    return main(["merge", str(bundle), "--results", str(target), *extra])


def test_a_genuine_bundle_merges_once_marked_self_reported(genuine_bundle, tmp_path, capsys):
    bundle, _ = genuine_bundle
    target = tmp_path / "board"
    assert _merge(bundle, target) == 2
    assert "--self-reported" in capsys.readouterr().err and not (target / "smoke").exists()
    assert _merge(bundle, target, "--dry-run") == 0
    assert _merge(bundle, target, "--self-reported") == 0
    records = load_records(target, "smoke")
    assert len(records) == 300
    assert {r["provenance"]["verification"] for r in records} == {"self-reported"}
    assert {r["provenance"]["bundle_sha256"] for r in records} == {submission.sha256_file(bundle)}
    capsys.readouterr()
    assert _merge(bundle, target, "--self-reported") == 0
    assert "0 records added" in capsys.readouterr().out and len(load_records(target, "smoke")) == 300

    stats = condition_stats(records)
    _, rows = summary_rows(stats)
    assert rows[0][0].startswith("li-entry") and rows[0][0].endswith(" ◇")
    assert all(row[2].endswith(" ◇") for row in condition_rows(stats, "li-entry")[1])
    # every page carries the mark: Markdown, HTML and LaTeX
    pages = tmp_path / "pages"
    assert main(["leaderboard", "--results", str(target), "--profile", "smoke", "--out", str(pages)]) == 0
    markdown = (pages / "leaderboard.md").read_text().splitlines()
    assert any(line.startswith("| li-entry") and "◇ |" in line for line in markdown)
    assert "◇" in (pages / "leaderboard.html").read_text()
    assert r"$\diamond$" in (pages / "leaderboard.tex").read_text()
    assert any(
        n.startswith("◇ self-reported: 300 records (li-entry)")
        for n in leaderboard_notes(records, target, "smoke", "li-entry")
    )


def test_official_records_carry_no_mark(genuine_bundle):
    _, results = genuine_bundle
    records = load_records(results, "smoke")
    stats = condition_stats(records)
    assert "self_reported" not in stats
    label = summary_rows(stats)[1][0][0]
    assert label.startswith("li-entry") and "◇" not in label
    assert not any("self-reported" in n for n in leaderboard_notes(records, results, "smoke", "li-entry"))


def test_a_tampered_or_partial_bundle_is_refused(genuine_bundle, tmp_path, capsys):
    header, records = _lines(genuine_bundle[0])
    tampered = copy.deepcopy(records)
    tampered[5]["provenance"]["dataset_sha256"] = "0" * 64
    assert _merge(_write(tmp_path / "bad.gz", header, tampered), tmp_path / "other", "--self-reported") == 2
    err = capsys.readouterr().err
    assert "not this suite's frozen one" in err and err.count("\n") == 1
    assert (
        _merge(_write(tmp_path / "part.gz", header, records[:-10]), tmp_path / "other", "--self-reported")
        == 2
    )
    assert "10 of the 300 trials have no record" in capsys.readouterr().err
    assert not (tmp_path / "other" / "smoke").exists()


def _rename(header: dict, records: list[dict], name: str, *, in_header: bool = True) -> None:
    if in_header:
        header["method"] = name
    for r in records:
        r["method"] = name


def _set(index: int, **changes):
    def forge(header: dict, records: list[dict]) -> None:
        for key, value in changes.items():
            where = records[index]
            *path, last = key.split("__")
            for part in path:
                where = where[part]
            where[last] = value

    return forge


def _pad_trials(header: dict, records: list[dict]) -> None:
    records += [{**r, "trial": r["trial"] + 30} for r in copy.deepcopy(records)]


def _retry_after_ok(header: dict, records: list[dict]) -> None:
    records.append({**copy.deepcopy(records[0]), "attempt": 2, "metrics": {"rmse": 0.0, "rmse_paper": 0.0}})


FORGERIES = {
    "absolute method": (lambda h, rs: _rename(h, rs, "/abs/path"), "path separator"),
    "method with ..": (lambda h, rs: _rename(h, rs, "..x"), "path separator or '..'"),
    "protocol with ../": (_set(4, protocol="../../../escape"), "path separator"),
    "control character in a system": (_set(3, system="lorenz63\n"), "control character"),
    "control character in a split": (_set(3, split="id\x1b[2J"), "control character"),
    "control character in the method": (lambda h, rs: _rename(h, rs, "li\x00entry"), "control character"),
    "a built-in's name": (lambda h, rs: _rename(h, rs, "pidm-dp"), "pidm-dp is a built-in method"),
    "header says pidm-dp": (lambda h, rs: h.update(method="pidm-dp"), "a record of 'li-entry'/'smoke'"),
    "records say pidm-dp": (_set(7, method="pidm-dp"), "a record of 'pidm-dp'/'smoke'"),
    "negative rmse_paper": (_set(0, metrics__rmse_paper=-50.0), "metrics.rmse_paper = -50.0 is negative"),
    "negative nrmse": (_set(0, metrics__nrmse=-1.0), "metrics.nrmse = -1.0 is negative"),
    "infinite rmse": (_set(0, metrics__rmse=float("inf")), "metrics.rmse = inf is not finite"),
    "NaN rmse_paper of a failed trial": (
        _set(0, status="failed", metrics__rmse_paper=float("nan")),
        "metrics.rmse_paper = nan is not finite",
    ),
    "trials 30-59": (_pad_trials, "trial 30 is outside the frozen id trials 0-29"),
    "an attempt twice": (lambda h, rs: rs.append(copy.deepcopy(rs[0])), "attempts [1, 1]"),
    "a retry after a scored attempt": (_retry_after_ok, "a retry after a scored attempt"),
}


@pytest.fixture
def board(genuine_bundle, tmp_path):
    """A leaderboard folder that already holds an official run of linear-interp."""
    target = tmp_path / "board"
    shutil.copytree(genuine_bundle[1] / "smoke" / "li-entry", target / "smoke" / "linear-interp")
    for path in (target / "smoke" / "linear-interp").glob("*.jsonl"):
        path.write_text(path.read_text().replace('"li-entry"', '"linear-interp"'))
    return target


@pytest.mark.parametrize("case", list(FORGERIES))
def test_a_forged_bundle_is_refused_in_one_line_and_changes_nothing(
    case, genuine_bundle, board, tmp_path, capsys
):
    forge, expected = FORGERIES[case]
    header, records = _lines(genuine_bundle[0])
    forge(header, records)
    forged = _write(tmp_path / "forged.gz", header, records)
    before = _tree(tmp_path)
    capsys.readouterr()
    assert _merge(forged, board, "--self-reported") == 2
    err = capsys.readouterr().err
    assert expected in err and err.count("\n") == 1, err
    assert _tree(tmp_path) == before
    assert _merge(forged, board, "--dry-run") == 1
    assert expected in capsys.readouterr().out


def test_a_bundle_cannot_change_another_sources_records(genuine_bundle, board, tmp_path, capsys):
    header, records = _lines(genuine_bundle[0])
    # the target holds li-entry from a run of this suite: no bundle adds to it
    shutil.copytree(genuine_bundle[1] / "smoke" / "li-entry", board / "smoke" / "li-entry")
    before = _tree(board)
    assert _merge(genuine_bundle[0], board, "--self-reported") == 2
    assert "already holds li-entry from a run of this suite" in capsys.readouterr().err
    assert _tree(board) == before
    # the target holds li-entry from one bundle: another bundle of the same name is refused
    shutil.rmtree(board / "smoke" / "li-entry")
    assert _merge(genuine_bundle[0], board, "--self-reported") == 0
    before = _tree(board)
    resubmitted = _write(tmp_path / "again.gz", {**header, "created": "later"}, records)
    capsys.readouterr()
    assert _merge(resubmitted, board, "--self-reported") == 2
    err = capsys.readouterr().err
    assert f"already holds li-entry from {submission.sha256_file(genuine_bundle[0])}" in err
    assert err.count("\n") == 1 and _tree(board) == before


def _bomb(path: Path, header: dict, block: bytes, blocks: int) -> Path:
    with gzip.open(path, "wb", compresslevel=9) as f:
        f.write((json.dumps(header) + "\n").encode())
        for _ in range(blocks):
            f.write(block)
    assert path.stat().st_size < 1 << 20
    return path


@pytest.mark.parametrize(
    ("block", "expected"),
    [
        ((b" " * 1023 + b"\n") * 1024, f"decompresses to more than {submission.MAX_BUNDLE_BYTES} bytes"),
        (b"\n" * (1 << 20), f"holds more than {submission.MAX_BUNDLE_LINES} lines"),
    ],
    ids=["bytes", "lines"],
)
def test_a_gzip_bomb_is_refused_while_it_decompresses(block, expected, genuine_bundle, tmp_path, capsys):
    # 128 MB of blank lines, under 1 MB compressed
    bomb = _bomb(tmp_path / "bomb.gz", _lines(genuine_bundle[0])[0], block, 128)
    tracemalloc.start()
    try:
        assert _merge(bomb, tmp_path / "board", "--dry-run") == 2
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    err = capsys.readouterr().err
    assert expected in err and err.count("\n") == 1
    assert peak < 16 << 20


def test_a_long_line_or_a_large_file_is_refused(genuine_bundle, tmp_path, capsys, monkeypatch):
    header, records = _lines(genuine_bundle[0])
    records[3]["diagnostics"]["padding"] = "x" * submission.MAX_LINE_BYTES
    long_line = _write(tmp_path / "long.gz", header, records)
    assert _merge(long_line, tmp_path / "board", "--dry-run") == 2
    err = capsys.readouterr().err
    assert f"line 5 is longer than {submission.MAX_LINE_BYTES} bytes" in err and err.count("\n") == 1
    monkeypatch.setattr(submission, "MAX_BUNDLE_BYTES", 1000)
    assert _merge(genuine_bundle[0], tmp_path / "board", "--self-reported") == 2
    assert "above the cap of 1000" in capsys.readouterr().err
    assert not (tmp_path / "board" / "smoke").exists()


def test_a_plugin_name_registered_here_by_another_distribution_is_refused(
    genuine_bundle, tmp_path, capsys, monkeypatch
):
    from pidm_bench.core.registry import MethodEntry

    taken = MethodEntry("li-entry", "other_pkg.methods:Other", "other-dist", "1.0", None)
    monkeypatch.setattr(submission, "registry", lambda: {"li-entry": taken})
    assert _merge(genuine_bundle[0], tmp_path / "board", "--self-reported") == 2
    err = capsys.readouterr().err
    assert "li-entry is registered here by other-dist, this bundle is from ['pidm-bench']" in err
    assert err.count("\n") == 1 and not (tmp_path / "board" / "smoke").exists()


@pytest.fixture(scope="module")
def verified_bundle(genuine_bundle, tmp_path_factory):
    """The genuine bundle in a folder of its own, verified there (its report beside it)."""
    if not sandbox.probe()[0]:
        pytest.skip("bubblewrap does not run here: nothing verifies without the sandbox")
    bundle = Path(shutil.copy(genuine_bundle[0], tmp_path_factory.mktemp("verified")))
    assert main(["verify", str(bundle)]) == 0
    return bundle, report_path(bundle)


def _verify(bundle: Path, capsys) -> dict:
    """Verify ``bundle`` (expected not to pass) and return its report."""
    capsys.readouterr()
    assert main(["verify", str(bundle)]) == 1
    return json.loads(report_path(bundle).read_text())


def test_an_honest_bundle_verifies_and_merges_as_verified(verified_bundle, tmp_path, capsys):
    bundle, report_file = verified_bundle
    report = json.loads(report_file.read_text())
    assert report["passed"] is True and report["bundle_sha256"] == submission.sha256_file(bundle)
    assert len(report["conditions"]) == 10
    assert {c["status"] for c in report["conditions"].values()} == {"reproduced"}
    assert sum(c["scored_trials"] for c in report["conditions"].values()) == 300
    assert report["tolerance"] == {"relative": 1e-9, "metrics": ["rmse", "rmse_paper"], "status": "equal"}
    # a seeded sample of every condition was rerun here and reproduced what was submitted
    reruns = [c["rerun"] for c in report["conditions"].values()]
    assert all(r["status"] == "reproduced" and len(r["trials"]) == RERUN_TRIALS for r in reruns)
    assert {r["isolation"] for r in reruns} == {isolation_here()} == {report["rerun"]["isolation"]}
    assert len({tuple(r["trials"]) for r in reruns}) > 1  # each condition draws its own sample
    assert any(n.startswith("private (with --private DIR)") for n in report["notes"])
    assert report["installed"] == {"from": "the method as installed here (the bundle carries no wheel)"}
    assert _merge(bundle, tmp_path / "found") == 0  # the report beside the bundle
    assert _merge(bundle, tmp_path / "named", "--report", str(report_file)) == 0
    for target in (tmp_path / "found", tmp_path / "named"):
        records = load_records(target, "smoke")
        assert len(records) == 300 and {r["provenance"]["verification"] for r in records} == {"verified"}
        label = summary_rows(condition_stats(records))[1][0][0]
        assert label.startswith("li-entry") and "◇" not in label


def test_a_bundle_without_a_report_is_refused_unless_self_reported(genuine_bundle, tmp_path, capsys):
    bundle = Path(shutil.copy(genuine_bundle[0], tmp_path))
    assert _merge(bundle, tmp_path / "board") == 2
    err = capsys.readouterr().err
    assert f"run 'pidm-bench verify {bundle}'" in err and err.count("\n") == 1
    assert not (tmp_path / "board").joinpath("smoke").exists()


def _divide_metrics(records: list[dict], saved: list[dict]) -> None:
    for r in records:
        for name in ("rmse", "rmse_paper"):
            r["metrics"][name] /= 100


def _zero_reconstructions(records: list[dict], saved: list[dict]) -> None:
    for line in saved:
        states = line[submission.RECONSTRUCTION]["states"]
        line[submission.RECONSTRUCTION]["states"] = [[0.0] * len(row) for row in states]


@pytest.mark.parametrize("forge", [_divide_metrics, _zero_reconstructions], ids=["metrics / 100", "zeros"])
def test_scores_its_reconstructions_do_not_give_differ_and_are_refused(
    forge, genuine_bundle, tmp_path, capsys
):
    header, records = _lines(genuine_bundle[0])
    saved = _saved(genuine_bundle[0])
    honest = {(r["system"], r["split"], r["trial"]): r["metrics"]["rmse"] for r in records}
    forge(records, saved)
    forged = _write(tmp_path / "forged.gz", header, records, saved)
    report = _verify(forged, capsys)
    assert report["passed"] is False and report["bundle_sha256"] == submission.sha256_file(forged)
    assert {c["status"] for c in report["conditions"].values()} == {"differs"}
    first = report["conditions"]["lorenz63-id"]["first_difference"]
    assert first["trial"] == 0 and first["field"] == "metrics.rmse"
    submitted, recomputed = first["submitted"], first["recomputed"]
    if forge is _divide_metrics:  # recomputed from the reconstructions, never taken from the metrics
        assert recomputed == pytest.approx(honest[("lorenz63", "id", 0)], rel=1e-12)
        assert submitted == pytest.approx(recomputed / 100, rel=1e-12)
    else:
        assert submitted == honest[("lorenz63", "id", 0)] and recomputed != submitted
    capsys.readouterr()
    assert _merge(forged, tmp_path / "board") == 2
    err = capsys.readouterr().err
    assert "is not a passing verification report" in err and err.count("\n") == 1
    assert not (tmp_path / "board").joinpath("smoke").exists()


def test_a_bundle_whose_scores_match_its_reconstructions_is_still_rerun_and_refused(
    genuine_bundle, tmp_path, capsys
):
    """Reconstructions that are not the method's, scored consistently (what rescoring alone
    believes): the rerun of a sample reproduces the method's own and tells them apart."""
    header, records = _lines(genuine_bundle[0])
    saved = _saved(genuine_bundle[0])
    by_trial = {(r["system"], r["split"], r["trial"]): r for r in records}
    for line in saved:
        item = line[submission.RECONSTRUCTION]
        ts = load_test_set(item["system"], item["split"])
        states = np.asarray(item["states"]) * 0.9  # not what linear interpolation gives
        item["states"] = states.tolist()
        record = by_trial[(item["system"], item["split"], item["trial"])]
        status, metrics = score_reconstruction(ts, item["trial"], x_hat=states, p_hat=None, diagnostics={})
        record["status"], record["metrics"] = status, metrics
    forged = _write(tmp_path / "rescored.gz", header, records, saved)
    capsys.readouterr()
    assert main(["verify", str(forged), "--rerun", "1"]) == 1
    report = json.loads(report_path(forged).read_text())
    entries = report["conditions"].values()
    assert all("first_difference" not in c for c in entries)  # the rescore alone believes it
    assert {c["status"] for c in entries} == {"differs"}
    assert {c["rerun"]["first_difference"]["field"] for c in entries} <= {"metrics.rmse", "states"}
    out = capsys.readouterr().out
    assert out.count("differs") == 10 and "metrics.rmse" in out


def test_a_report_for_another_bundle_is_refused(verified_bundle, tmp_path, capsys):
    honest, report_file = verified_bundle
    header, records = _lines(honest)
    other = _write(tmp_path / "other.gz", {**header, "created": "later"}, records, _saved(honest))
    assert _merge(other, tmp_path / "board", "--report", str(report_file)) == 2
    err = capsys.readouterr().err
    assert "is the report of another bundle" in err and err.count("\n") == 1
    shutil.copy(report_file, report_path(other))  # the honest report, beside the other bundle
    assert _merge(other, tmp_path / "board") == 2
    assert "is the report of another bundle" in capsys.readouterr().err
    assert not (tmp_path / "board").joinpath("smoke").exists()


def test_a_bundle_without_reconstructions_fails_verification_but_merges_self_reported(
    genuine_bundle, tmp_path, capsys
):
    header, records = _lines(genuine_bundle[0])
    bare = _write(tmp_path / "bare.gz", header, records)
    report = _verify(bare, capsys)
    assert {c["status"] for c in report["conditions"].values()} == {"failed"}
    first = report["conditions"]["lorenz63-id"]["first_missing"]
    assert first == {"trial": 0, "why": "no saved reconstruction in the bundle"}
    assert report["conditions"]["lorenz63-id"]["missing_trials"] == 30
    assert _merge(bare, tmp_path / "board") == 2
    err = capsys.readouterr().err
    assert "is not a passing verification report" in err and err.count("\n") == 1
    assert _merge(bare, tmp_path / "board", "--self-reported") == 0
    assert {r["provenance"]["verification"] for r in load_records(tmp_path / "board", "smoke")} == {
        "self-reported"
    }


@needs_bwrap
def test_a_plugins_bundle_carries_its_wheel_and_verify_installs_it_to_rerun(plugins, tmp_path, monkeypatch):
    """The example plugin's wheel rides in its bundle; verify, where the plugin is not
    installed, installs that wheel, reruns the sample with it, and leaves nothing behind."""
    import pidm_bench
    from pidm_bench.core.registry import registry

    wheels = tmp_path / "wheels"
    pip = [
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "--quiet",
        "--no-deps",
        "--no-build-isolation",
        "-w",
        str(wheels),
    ]
    subprocess.run([*pip, str(REPO / "examples" / "plugin")], check=True)
    [wheel] = wheels.glob("*.whl")
    results = tmp_path / "results"
    common = {"systems": ["lorenz63"], "splits": ["id"], "trials": 4, "profile": "smoke", "progress": False}
    pidm_bench.evaluate("hold-last", results_dir=results, save_reconstructions=True, **common)
    bundle = tmp_path / "hold-last.pidm-bundle.jsonl.gz"
    argv = ["bundle", "--method", "hold-last", "--profile", "smoke", "--results", str(results)]
    assert main([*argv, "--out", str(bundle), "--distribution", str(wheel)]) == 0
    # the maintainer's machine: the plugin is not installed
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != str(plugins)])
    monkeypatch.setenv("PYTHONPATH", "")
    registry.cache_clear()
    assert "hold-last" not in registry()
    assert main(["verify", str(bundle), "--rerun", "2"]) == 0
    report = json.loads(report_path(bundle).read_text())
    assert (
        report["installed"]["from"] == "the bundle's wheel" and report["installed"]["filename"] == wheel.name
    )
    [entry] = report["conditions"].values()
    assert entry["status"] == "reproduced" and entry["rerun"]["status"] == "reproduced"
    assert len(entry["rerun"]["trials"]) == 2
    assert "hold-last" not in registry()  # the installation is undone


def test_a_wheel_that_does_not_match_its_hash_is_refused(genuine_bundle, tmp_path, capsys):
    header, records = _lines(genuine_bundle[0])
    line = {"distribution": {"filename": "x-1.0-py3-none-any.whl", "sha256": "0" * 64, "base64": "AAAA"}}
    forged = _write(tmp_path / "wheel.gz", header, records, [*_saved(genuine_bundle[0]), line])
    capsys.readouterr()
    assert main(["verify", str(forged)]) == 2
    err = capsys.readouterr().err
    assert "does not match its stated sha256" in err and err.count("\n") == 1


def test_a_rerun_outside_the_sandbox_does_not_verify(genuine_bundle, tmp_path, monkeypatch, capsys):
    from pidm_bench.execution import verify as verify_module

    monkeypatch.setattr(verify_module, "isolation_here", lambda: "process")
    bundle = Path(shutil.copy(genuine_bundle[0], tmp_path))
    assert main(["verify", str(bundle), "--rerun", "1"]) == 1
    report = json.loads(report_path(bundle).read_text())
    reruns = [c["rerun"] for c in report["conditions"].values()]
    assert {r["status"] for r in reruns} == {"failed"} and {r["isolation"] for r in reruns} == {"process"}
    assert all("outside the sandbox" in r["why"] for r in reruns) and report["passed"] is False
    assert "outside the sandbox" in capsys.readouterr().out

"""The private test set: seeds derived from a secret key, built like the frozen test files with
the public normalisation, named by a fingerprint only; runs on it keep their records apart
from the public ones, and the summary compares the two."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from pidm_bench.cli import main
from pidm_bench.data.api import load_test_set
from pidm_bench.data.cache import trajectories
from pidm_bench.data.manifest import load_manifest
from pidm_bench.data.paths import DATASETS_ENV, package_datasets
from pidm_bench.data.private import build_private, fingerprint, private_seed, private_split
from pidm_bench.data.splits import SPLITS, TEST_SPLITS
from pidm_bench.isolation import sandbox
from pidm_bench.store.results import load_records

# one worker runs this module: its costly fixtures are built once (pytest-xdist loadgroup)
pytestmark = pytest.mark.xdist_group("private")

SYSTEM = "lorenz63"
KEY = b"a test key, never a real one: 3f9c1e7a"


@pytest.fixture(scope="module")
def private_set(tmp_path_factory):
    """The private set of lorenz63 under KEY, built once, with a cache of its own (to show
    the build leaves nothing there)."""
    root = tmp_path_factory.mktemp("private")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PIDM_BENCH_CACHE", str(root / "cache"))
        build_private(KEY, root / "set", [SYSTEM], progress=False)
    return root


def _key_file(tmp_path, content: bytes = KEY):
    path = tmp_path / "key"
    path.write_bytes(content)
    return path


def test_the_same_key_gives_bit_identical_files(private_set, tmp_path, capsys):
    again = tmp_path / "again"
    assert (
        main(
            [
                "datasets",
                "private",
                "--key",
                str(_key_file(tmp_path)),
                "--out",
                str(again),
                "--system",
                SYSTEM,
            ]
        )
        == 0
    )
    built = sorted(p.name for p in (private_set / "set").iterdir())
    assert built == sorted(p.name for p in again.iterdir())
    assert len(built) == 3  # the manifest and the ID and OOD files
    for name in built:
        assert (again / name).read_bytes() == (private_set / "set" / name).read_bytes(), name


def test_another_key_gives_other_seeds_and_trajectories(private_set):
    other = b"another key"
    for split in TEST_SPLITS:
        assert private_seed(other, system=SYSTEM, split=split) != private_seed(
            KEY, system=SYSTEM, split=split
        )
    mine = load_test_set(SYSTEM, "id", directory=private_set / "set")
    theirs = trajectories(
        SYSTEM, private_split(other, system=SYSTEM, split="id"), [0], use_cache=False, progress=False
    )
    assert not np.allclose(mine.states[0], theirs[0].states, atol=1e-3)


def test_seeds_are_not_the_public_streams_and_differ_by_system_and_split():
    seeds = {
        (s, split): private_seed(KEY, system=s, split=split)
        for s in ("lorenz63", "rossler")
        for split in TEST_SPLITS
    }
    public = {spec.seed for spec in SPLITS.values()}
    assert not set(seeds.values()) & public
    assert len(set(seeds.values())) == len(seeds)
    assert all(0 <= seed < 2**63 for seed in seeds.values())  # the files keep seeds as int64


def test_the_manifest_names_the_key_by_its_fingerprint_only(private_set):
    text = (private_set / "set" / "manifest.json").read_text()
    manifest = json.loads(text)
    assert manifest["private"]["key_fingerprint"] == fingerprint(KEY)
    assert KEY.decode() not in text
    for split in TEST_SPLITS:
        assert str(private_seed(KEY, system=SYSTEM, split=split)) not in text
        assert manifest["systems"][SYSTEM]["splits"][split]["seed"] is None
    # generated without the trajectory cache: no copy of the private truth outside the folder
    assert not (private_set / "cache" / "trajectories").exists()


def test_the_data_api_reads_it_with_the_public_normalisation(private_set):
    public = load_manifest(package_datasets())["systems"][SYSTEM]
    for split in TEST_SPLITS:
        ts = load_test_set(SYSTEM, split, directory=private_set / "set")
        assert ts.normalisation.to_dict() == public["normalisation"]
        assert len(ts) == SPLITS[split].size
        assert not np.allclose(ts.states, load_test_set(SYSTEM, split).states, atol=1e-3)
        observed = ts.mask.mean()
        assert 0.05 < observed < 0.15  # the public protocol: 10% of the steps observed


def _leaderboard(results, out):
    from pidm_bench.render.aggregate import condition_stats
    from pidm_bench.render.publish import write_leaderboard_tables

    records = load_records(results, "smoke")
    write_leaderboard_tables(condition_stats(records), records.notes(), out_dir=out, reference="enkf")
    return (out / "leaderboard.md").read_text()


def test_a_run_on_it_keeps_its_records_apart(private_set, results_dir, tmp_path, capsys, monkeypatch):
    # --datasets sets this process's $PIDM_BENCH_DATASETS, as a command's would: setenv records
    # the variable's state before the test, so teardown restores it (a delenv of an unset
    # variable records nothing, and the private folder would leak into later tests)
    monkeypatch.setenv(DATASETS_ENV, "")
    run = ["run", "--method", "enkf", "--system", SYSTEM, "--trials", "2", "--profile", "smoke"]
    where = ["--results", str(results_dir), "--workers", "1", "--quiet"]
    assert main([*run, *where]) == 0
    public_files = {p: p.read_bytes() for p in (results_dir / "smoke").rglob("*.jsonl")}
    board = _leaderboard(results_dir, tmp_path / "before")

    assert main([*run, *where, "--datasets", str(private_set / "set")]) == 0
    monkeypatch.delenv(DATASETS_ENV)  # --datasets names this process's datasets, as a command would
    folder = results_dir / f"private-{fingerprint(KEY)}" / "smoke" / "enkf"
    assert sorted(p.name for p in folder.glob("*.jsonl")) == ["lorenz63-id.jsonl", "lorenz63-ood.jsonl"]
    assert {p: p.read_bytes() for p in (results_dir / "smoke").rglob("*.jsonl")} == public_files
    assert _leaderboard(results_dir, tmp_path / "after") == board
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no record of the private set read as a stale public one
        assert load_records(results_dir, "smoke").stale == 0
        assert load_records(results_dir).stale == 0

    capsys.readouterr()
    assert main([*run, *where]) == 0  # the public rerun has nothing to do
    assert "skipped" in capsys.readouterr().out
    assert {p: p.read_bytes() for p in (results_dir / "smoke").rglob("*.jsonl")} == public_files

    out = tmp_path / "summary.md"
    argv = [
        "datasets",
        "private-summary",
        "--results",
        str(results_dir),
        "--datasets",
        str(private_set / "set"),
    ]
    assert main([*argv, "--profile", "smoke", "--out", str(out)]) == 0
    table = out.read_text()
    assert fingerprint(KEY) in table
    rows = [line for line in table.splitlines() if line.startswith("| enkf") and f"| {SYSTEM}" in line]
    assert [row.split("|")[3].strip() for row in rows] == ["id", "ood"]
    assert all("(2)" in row and "[" in row for row in rows)
    [per_method] = [line for line in table.splitlines() if line.startswith("| enkf") and line not in rows]
    cells = [c.strip() for c in per_method.split("|")[1:-1]]
    assert cells[1] == "2" and sum(int(c) for c in cells[3:]) == 2  # each condition counted once


def test_the_datasets_variable_also_sends_records_apart(private_set, results_dir, monkeypatch):
    from pidm_bench.execution.api import run_spec

    monkeypatch.setenv(DATASETS_ENV, str(private_set / "set"))
    spec = run_spec("enkf", [SYSTEM], profile="smoke", results_dir=results_dir)
    assert spec.results_dir == (results_dir / f"private-{fingerprint(KEY)}").resolve()
    monkeypatch.delenv(DATASETS_ENV)
    assert (
        run_spec("enkf", [SYSTEM], profile="smoke", results_dir=results_dir).results_dir
        == results_dir.resolve()
    )


@pytest.mark.parametrize("content", [None, b"", b" \n"])
def test_a_missing_or_empty_key_is_one_line(tmp_path, capsys, content):
    key = tmp_path / "key" if content is None else _key_file(tmp_path, content)
    assert main(["datasets", "private", "--key", str(key), "--out", str(tmp_path / "set")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--key" in err and "urandom" in err
    assert not (tmp_path / "set").exists()


def test_run_on_a_folder_without_a_manifest_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv(DATASETS_ENV, "")  # restored at teardown whatever the command sets
    argv = [
        "run",
        "--method",
        "enkf",
        "--profile",
        "smoke",
        "--datasets",
        str(tmp_path),
        "--results",
        str(tmp_path),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "datasets private --key" in err


@pytest.mark.skipif(
    not sandbox.probe()[0], reason="bubblewrap does not run here: nothing verifies without it"
)
def test_verify_runs_the_method_on_the_private_set_beside_the_public_score(private_set, tmp_path, capsys):
    import pidm_bench
    from pidm_bench.execution.verify import report_path

    results = tmp_path / "results"
    common = {"systems": [SYSTEM], "splits": ["id"], "trials": 5, "profile": "smoke", "progress": False}
    pidm_bench.evaluate(
        "linear-interp", results_dir=results, label="li-entry", save_reconstructions=True, **common
    )
    bundle = tmp_path / "li.pidm-bundle.jsonl.gz"
    argv = [
        "bundle",
        "--method",
        "li-entry",
        "--profile",
        "smoke",
        "--results",
        str(results),
        "--out",
        str(bundle),
    ]
    assert main(argv) == 0
    assert main(["verify", str(bundle), "--rerun", "1", "--private", str(private_set / "set")]) == 0
    report = json.loads(report_path(bundle).read_text())
    held = report["conditions"][f"{SYSTEM}-id"]["private"]
    assert held["n"] == 30 and held["failed"] == 0
    assert held["public_mean"] == pytest.approx(
        np.mean([r["metrics"]["rmse_paper"] for r in load_records(results, "smoke")]), rel=1e-12
    )
    assert held["ratio"] == pytest.approx(held["private_mean"] / held["public_mean"], rel=1e-12)
    assert held["ci"][0] < held["ratio"] < held["ci"][1]
    assert "private: mean" in capsys.readouterr().out
    capsys.readouterr()
    assert main(["verify", str(bundle), "--private", str(tmp_path)]) == 2  # not a private set: one line
    err = capsys.readouterr().err
    assert "is not a private test set" in err and err.count("\n") == 1

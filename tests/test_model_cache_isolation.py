"""Each method its own model cache: a hostile plugin that overwrites esn's cached model (a
zeroed weights file, a ``fitted_at`` in the future) cannot in the sandbox, and without it the
poisoned entry is caught by the harness's hash index and refitted (esn's scores unchanged);
a plugin that claims esn's fit identity files its models under its own folder."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from pidm_bench.execution.runner import run
from pidm_bench.execution.spec import RunSpec
from pidm_bench.isolation import sandbox
from pidm_bench.store.model_cache import ensure_recorded, owner_directory
from pidm_bench.store.results import load_records

needs_bwrap = pytest.mark.skipif(not sandbox.probe()[0], reason="bubblewrap does not run here")


@pytest.fixture
def private_cache(tmp_path, monkeypatch):
    """A model cache of this test's own, sharing the (content-checked) trajectory cache."""
    from pidm_bench.data.paths import CACHE_ENV, cache_dir

    shared = cache_dir() / "trajectories"
    shared.mkdir(parents=True, exist_ok=True)
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "trajectories").symlink_to(shared.resolve())
    monkeypatch.setenv(CACHE_ENV, str(cache))
    return cache


def _run(results_dir: Path, method: str, isolation: str = "process") -> list[dict]:
    spec = RunSpec(
        method=method,
        systems=["lorenz63"],
        splits=["id"],
        trials=2,
        profile="smoke",
        results_dir=results_dir,
        progress=False,
        retries=0,
        isolation=isolation,
    )
    run(spec)
    return [r for r in load_records(results_dir) if r["method"] == method]


def _esn_files() -> dict[str, str]:
    entries = [e for e in sorted((owner_directory("pidm-bench") / "esn").glob("lorenz63/*")) if e.is_dir()]
    return {
        f"{p.parent.name}/{p.name}": hashlib.sha256(p.read_bytes()).hexdigest()
        for e in entries
        for p in e.iterdir()
    }


def _rmse(records: list[dict]) -> list[float]:
    return [r["metrics"]["rmse"] for r in sorted(records, key=lambda r: r["trial"])]


@needs_bwrap
def test_a_sandboxed_plugin_cannot_write_another_methods_cached_model(private_cache, tmp_path, plugins):
    _run(tmp_path / "esn", "esn")
    before = _esn_files()
    assert before
    records = _run(tmp_path / "poison", "poisons-cache", isolation="sandbox")
    assert {r["status"] for r in records} == {"ok"}
    assert _esn_files() == before
    # its claim of esn's fit identity filed its model under its own distribution's folder
    assert list((owner_directory("pidm-bench-test-plugins") / "esn" / "lorenz63").glob("*/poison.json"))


def test_without_the_sandbox_a_poisoned_entry_is_caught_by_hash_and_refitted(
    private_cache, tmp_path, plugins, capfd
):
    honest = _rmse(_run(tmp_path / "esn", "esn"))
    before = _esn_files()
    _run(tmp_path / "poison", "poisons-cache")
    assert _esn_files() != before  # the write went through: nothing but the index stops it
    capfd.readouterr()
    again = _run(tmp_path / "esn-again", "esn")
    assert "is not the one the harness recorded" in capfd.readouterr().err
    assert _rmse(again) == honest
    weights = {k: v for k, v in before.items() if k.endswith("esn.npz")}
    assert weights and {k: v for k, v in _esn_files().items() if k in weights} == weights  # refitted


def test_a_worker_cannot_vouch_for_another_methods_entry(private_cache):
    esn_entry = owner_directory("pidm-bench") / "esn" / "lorenz63" / "key"
    esn_entry.mkdir(parents=True)
    with pytest.raises(ValueError, match="outside its own folder"):
        ensure_recorded(esn_entry, owner="pidm-bench-test-plugins", fitted=True)

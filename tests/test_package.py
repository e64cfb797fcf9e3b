"""pidm-bench as a package: the Python API, the version, saved reconstructions, shipped
checkpoints, Dask workers, and a wheel that runs from any folder (submission bundles:
test_submission.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import venv
import zipfile
from pathlib import Path

import numpy as np
import pytest

import pidm_bench
from pidm_bench.core.errors import BenchError
from pidm_bench.core.interface import Method, ObservationBatch, Reconstruction
from pidm_bench.isolation.host import WORKER_MALLOC_TUNABLES
from pidm_bench.science.metrics import rmse
from pidm_bench.store import shipped
from pidm_bench.store.reconstructions import read_reconstructions, reconstructions_dir
from pidm_bench.store.results import load_records, results_file

ROOT = Path(__file__).resolve().parents[1]


class MeanOfObservations(Method):
    """Every step takes the mean of its trial's observations (a method of a test module: a
    worker imports it by name)."""

    name = "mean-of-observations"
    profiles = {p: {"shift": 0.0} for p in ("smoke", "cpu", "paper")}

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        mean = np.nanmean(batch.y, axis=1, keepdims=True) + self.config["shift"]
        return Reconstruction(states=np.broadcast_to(mean, batch.y.shape).astype(float))


class ReportsItsAllocator(MeanOfObservations):
    """The same reconstruction, reporting the malloc tunables its worker got."""

    name = "reports-its-allocator"

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        report = {"glibc_tunables": os.environ.get("GLIBC_TUNABLES")}
        states = super().reconstruct(batch).states
        return Reconstruction(states=states, diagnostics=[report] * len(batch))


def _evaluate(method, results_dir, **kw):
    kw.setdefault("systems", ["lorenz63"])
    kw.setdefault("splits", ["id"])
    kw.setdefault("trials", 3)
    return pidm_bench.evaluate(method, profile="smoke", results_dir=results_dir, progress=False, **kw)


def test_version_and_python_dash_m():
    out = subprocess.run([sys.executable, "-m", "pidm_bench", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"pidm-bench {pidm_bench.__version__}"


def test_evaluate_takes_a_name_a_class_or_an_instance(results_dir):
    by_name = _evaluate("linear-interp", results_dir)
    assert list(by_name["trial"]) == [0, 1, 2] and (by_name["status"] == "ok").all()
    assert by_name.attrs["counts"] == {"lorenz63": {"skipped": 0, "ok": 3}}
    by_class = _evaluate(MeanOfObservations, results_dir)
    assert (by_class["method"] == "mean-of-observations").all()
    assert (by_class["isolation"] == "process").all()  # importable by name: a worker ran it
    from pidm_bench.systems import get_system

    instance = MeanOfObservations(get_system("lorenz63"), {"shift": 1.0})
    shifted = _evaluate(instance, results_dir, label="shifted")
    assert (shifted["m.rmse"].to_numpy() != by_class["m.rmse"].to_numpy()).all()
    with pytest.raises(BenchError, match="not 42"):
        _evaluate(42, results_dir)


@pytest.mark.parametrize("own", [None, "glibc.malloc.arena_max=2"])
def test_a_worker_keeps_freed_memory_unless_the_caller_tunes_malloc_itself(results_dir, monkeypatch, own):
    if own is None:
        monkeypatch.delenv("GLIBC_TUNABLES", raising=False)
    else:
        monkeypatch.setenv("GLIBC_TUNABLES", own)
    frame = _evaluate(ReportsItsAllocator, results_dir, trials=2)
    assert (frame["isolation"] == "process").all()
    tunables = {r["diagnostics"]["glibc_tunables"] for r in load_records(results_dir)}
    assert tunables == {own or WORKER_MALLOC_TUNABLES}


def test_a_class_defined_in_a_function_runs_in_process(results_dir):
    class Local(MeanOfObservations):
        name = "local-mean"

    frame = _evaluate(Local, results_dir, trials=2)
    assert (frame["isolation"] == "in-process").all() and (frame["status"] == "ok").all()
    with pytest.raises(BenchError, match="cannot be imported by a worker"):
        _evaluate(Local, results_dir, isolation="process")


def test_saved_reconstructions_are_what_was_scored(results_dir):
    frame = _evaluate("linear-interp", results_dir, save_reconstructions=True)
    folder = reconstructions_dir(results_file(results_dir, "smoke", "linear-interp", "lorenz63", "id"))
    saved = read_reconstructions(folder)
    assert sorted(saved["trial"].unique()) == [0, 1, 2] and len(saved) == 3000
    from pidm_bench.data.api import load_test_set

    truth = load_test_set("lorenz63", "id")
    for trial, group in saved.groupby("trial"):
        states = group[["x", "y", "z"]].to_numpy()
        recorded = frame.set_index("trial").loc[trial, "m.rmse"]
        assert rmse(states, truth.states[trial]) == pytest.approx(recorded, rel=1e-12)


def test_a_shipped_checkpoint_is_used_refused_when_it_does_not_match_and_ignored_by_retrain(
    results_dir, tmp_path, monkeypatch
):
    from pidm_bench.core.registry import get_method
    from pidm_bench.store.model_cache import fit_and_record, model_directory
    from pidm_bench.systems import get_system

    system = get_system("rossler")
    cls = get_method("enkf")
    method = cls(system, cls.configure("smoke", system))
    fit_and_record(method, "rossler", owner="pidm-bench", progress=False)
    entry, key = model_directory(method, "rossler", owner="pidm-bench")
    root = tmp_path / "checkpoints"
    card = shipped.export(entry, "ensemble-climatology", "rossler", root)
    assert card["model_key"] == key and set(card["files"]) >= {"fit_info.json"}
    # what `pidm-bench checkpoints compare` reports: a model trained here against the shipped one
    assert shipped.differing_files(entry, "ensemble-climatology", "rossler", root) == []
    retrained = tmp_path / "retrained"
    shutil.copytree(entry, retrained)
    weights = next(p for p in sorted(retrained.iterdir()) if p.name != "fit_info.json")
    weights.write_bytes(weights.read_bytes() + b"\0")
    (retrained / "fit_info.json").write_text("{}")  # timings differ on every fit: not compared
    assert shipped.differing_files(retrained, "ensemble-climatology", "rossler", root) == [weights.name]
    monkeypatch.setattr(shipped, "SHIPPED", root)
    monkeypatch.setenv("PIDM_BENCH_CACHE", str(tmp_path / "fresh-cache"))  # a fresh machine
    info = fit_and_record(
        cls(system, cls.configure("smoke", system)), "rossler", owner="pidm-bench", progress=False
    )
    assert info["cached"] is True and info["shipped_checkpoint"].endswith("rossler")
    other = cls(system, cls.configure("smoke", system, {"climatology_trajectories": 3}))
    with pytest.warns(shipped.CheckpointWarning, match="trained with another configuration"):
        shipped.restore(
            "ensemble-climatology",
            "rossler",
            model_directory(other, "rossler", owner="pidm-bench")[1],
            tmp_path / "x",
        )
    (root / "ensemble-climatology" / "rossler" / "fit_info.json").write_text("{}")
    with pytest.warns(shipped.CheckpointWarning, match="damaged"):
        assert not shipped.restore("ensemble-climatology", "rossler", key, tmp_path / "y")
    run_start = time.time()
    retrained = fit_and_record(
        cls(system, cls.configure("smoke", system)),
        "rossler",
        owner="pidm-bench",
        progress=False,
        refit_before=run_start,
    )
    assert retrained["cached"] is False
    # a second variant of the same run (same network) loads what the first just trained
    again = fit_and_record(
        cls(system, cls.configure("smoke", system)),
        "rossler",
        owner="pidm-bench",
        progress=False,
        refit_before=run_start,
    )
    assert again["cached"] is True and again["fitted_at"] == retrained["fitted_at"]
    # a later --retrain run trains anew
    later = fit_and_record(
        cls(system, cls.configure("smoke", system)),
        "rossler",
        owner="pidm-bench",
        progress=False,
        refit_before=time.time(),
    )
    assert later["cached"] is False and later["fitted_at"] > retrained["fitted_at"]


def test_dask_workers_fit_and_score_like_a_local_run(results_dir, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    # Dask's nanny gives each worker one OpenMP thread; torch's sums depend on the thread count
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    local = _evaluate("pidm-dp", tmp_path / "local", systems=["rossler"], trials=2)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        ) as c,
        distributed.Client(c) as client,
    ):
        remote = _evaluate(
            "pidm-dp", results_dir, systems=["rossler"], trials=2, executor=client.get_executor()
        )
    assert (remote["status"] == "ok").all()
    np.testing.assert_allclose(remote["m.rmse"].to_numpy(), local["m.rmse"].to_numpy(), rtol=1e-6)


def test_the_wheel_runs_from_any_folder_without_a_top_level_methods_package(tmp_path):
    source = tmp_path / "source"  # a copy: building in place would leave build/ in the checkout
    skipped = shutil.ignore_patterns(".git", ".cache", "leaderboard", "build", "*.egg-info")
    shutil.copytree(ROOT, source, ignore=skipped)
    wheels = tmp_path / "wheels"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(wheels),
            str(source),
        ],
        check=True,
    )
    (wheel,) = wheels.glob("pidm_bench-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert not any(n.startswith("methods/") for n in names)
    assert "pidm_bench/datasets/manifest.json" in names and "pidm_bench/methods/enkf.py" in names
    env_dir = tmp_path / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=False)
    python = env_dir / "bin" / "python"
    pip = [sys.executable, "-m", "pip", "--python", str(python)]
    subprocess.run([*pip, "install", "--quiet", "--no-deps", str(wheel)], check=True)
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "methods").mkdir(parents=True)  # a user's own folder of that name
    (elsewhere / "methods" / "__init__.py").write_text("raise ImportError('not pidm-bench')\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PIDM_BENCH_DATASETS")}

    def cli(*args):
        return subprocess.run(
            [str(python), "-m", "pidm_bench", *args],
            cwd=elsewhere,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )

    where = cli("datasets", "verify")
    assert where.returncode == 0, where.stdout + where.stderr
    located = subprocess.run(
        [str(python), "-c", "import pidm_bench; print(pidm_bench.__file__)"],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
    )
    assert str(env_dir) in located.stdout
    run = cli(
        "run",
        "--method",
        "enkf",
        "--system",
        "rossler",
        "--split",
        "id",
        "--trials",
        "2",
        "--profile",
        "smoke",
        "--results",
        "r",
        "--quiet",
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert len(load_records(elsewhere / "r", "smoke")) == 2

"""The runner: records with provenance, resumption after a kill, failures recorded and the
run going on, and the leaderboard showing them."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from pidm_bench.execution.runner import run
from pidm_bench.execution.spec import RunSpec
from pidm_bench.render.publish import write_leaderboard
from pidm_bench.store.results import load_records


def _spec(results_dir, method="linear-interp", **kw):
    return RunSpec(
        method=method,
        systems=["lorenz63"],
        splits=["id"],
        trials=4,
        profile="smoke",
        results_dir=results_dir,
        progress=False,
        **kw,
    )


def test_records_carry_metrics_and_provenance_and_reruns_skip(results_dir):
    counts = run(_spec(results_dir))
    assert counts["lorenz63"]["ok"] == 4
    records = load_records(results_dir)
    assert sorted(r["trial"] for r in records) == [0, 1, 2, 3]
    r = records[0]
    assert r["status"] == "ok" and r["metrics"]["rmse"] > 0 and np.isfinite(r["metrics"]["mle_truth"])
    assert set(r["metrics"]["mape_midpoint"]) == {"sigma", "rho", "beta"}
    prov = r["provenance"]
    assert prov["dataset_sha256"] and prov["suite_version"] and prov["libraries"]["numpy"]
    assert prov["device"] == "cpu" and prov["git_commit"]
    again = run(_spec(results_dir))
    assert again["lorenz63"] == {"skipped": 4}
    assert len(load_records(results_dir)) == 4


def test_records_on_other_test_data_are_rerun_and_left_out(results_dir):
    from pidm_bench.store.results import StaleResultWarning, read_records, results_file

    run(_spec(results_dir))
    path = results_file(results_dir, "smoke", "linear-interp", "lorenz63", "id")
    records = list(read_records(path))
    records[0]["provenance"]["dataset_sha256"] = "0" * 64  # as if made on a rebuilt test file
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    with pytest.warns(StaleResultWarning, match="1 records"):
        assert len(load_records(results_dir)) == 3
    assert run(_spec(results_dir))["lorenz63"] == {"skipped": 3, "ok": 1}
    with pytest.warns(StaleResultWarning):
        assert sorted(r["trial"] for r in load_records(results_dir)) == [0, 1, 2, 3]


def _key(ts, i):
    """What the test plugins pick a trial by: its largest first-channel observation."""
    return float(np.nanmax(ts.y[i, :, 0]))


def test_failing_and_diverging_trials_are_recorded_and_the_run_goes_on(results_dir, plugins, tmp_path):
    from pidm_bench.data.api import load_test_set

    ts = load_test_set("lorenz63", "id")
    run(_spec(results_dir, "flaky", overrides={"bad": [_key(ts, 1)], "nan": _key(ts, 2)}, retries=0))
    run(_spec(results_dir, "wrong-shape", retries=0))
    by = {(r["method"], r["trial"]): r for r in load_records(results_dir)}
    assert [by[("flaky", i)]["status"] for i in range(4)] == ["ok", "failed", "diverged", "ok"]
    assert "this trial breaks the method" in by[("flaky", 1)]["error"]
    wrong = by[("wrong-shape", 0)]
    assert wrong["status"] == "failed" and "shape" in wrong["error"] and "(4, 1000, 3)" not in wrong["error"]
    paths = write_leaderboard(results_dir, "smoke", tmp_path / "board", reference="flaky")
    text = (tmp_path / "board" / "leaderboard_conditions.md").read_text()
    assert "flaky" in text and "wrong-shape" in text
    assert any(p.suffix == ".tex" for p in paths) and any(p.suffix == ".html" for p in paths)


def _cli(args, plugin_path, results_dir, **kw):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_path), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen(
        [sys.executable, "-m", "pidm_bench.cli", *args, "--results", str(results_dir)]
        if args[0] == "run"
        else [sys.executable, "-m", "pidm_bench.cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_a_pip_installed_plugin_is_listed_checked_and_run(plugin_path, results_dir):
    out, _ = _cli(["list"], plugin_path, results_dir).communicate(timeout=120)
    assert "hold-last" in out and "pidm-bench-example-plugin" in out
    check = _cli(["check-plugin", "hold-last"], plugin_path, results_dir)
    out, err = check.communicate(timeout=300)
    assert check.returncode == 0, out + err
    assert "conforms" in out
    proc = _cli(
        ["run", "--method", "hold-last", "--system", "rossler", "--split", "id", "--trials", "2", "--quiet"],
        plugin_path,
        results_dir,
    )
    proc.communicate(timeout=300)
    assert proc.returncode == 0
    assert len(load_records(results_dir, "cpu")) == 2


def test_a_killed_run_resumes_without_losing_or_duplicating_a_trial(plugin_path, results_dir, hold_last_args):
    args = hold_last_args(12, 0.4)
    proc = _cli(args, plugin_path, results_dir)
    files = lambda: list(results_dir.glob("cpu/hold-last/*.jsonl"))  # noqa: E731
    deadline = time.time() + 240
    while time.time() < deadline:
        if files() and len(files()[0].read_text().splitlines()) >= 3:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = [json.loads(line) for line in files()[0].read_text().splitlines() if line.strip().endswith("}")]
    assert 3 <= len(before) < 12
    resumed = _cli(args, plugin_path, results_dir)
    resumed.communicate(timeout=300)
    after = load_records(results_dir, "cpu")
    trials = sorted(r["trial"] for r in after)
    assert trials == list(range(12))
    finished = {r["trial"]: r["finished_at"] for r in after}
    assert all(finished[r["trial"]] == r["finished_at"] for r in before)


def test_cli_errors_are_one_line(results_dir):
    for args in (
        ["run", "--method", "nope"],
        ["run", "--method", "linear-interp", "--system", "nope"],
        ["run", "--method", "linear-interp", "--split", "test"],
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "pidm_bench.cli", *args, "--results", str(results_dir)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 2
        assert proc.stderr.count("\n") == 1 and "valid" in proc.stderr


def test_a_hanging_trial_times_out_and_the_run_goes_on(results_dir, plugins):
    from pidm_bench.data.api import load_test_set

    stuck = _key(load_test_set("lorenz63", "id"), 1)
    run(_spec(results_dir, "hangs", timeout_s=2.0, overrides={"stuck": stuck}, retries=0))
    status = {r["trial"]: (r["status"], r["error"]) for r in load_records(results_dir)}
    assert [status[i][0] for i in range(4)] == ["ok", "failed", "ok", "ok"]
    assert "no answer to reconstruct after 2 s" in status[1][1]


def test_systems_fan_out_to_local_processes(results_dir):
    spec = RunSpec(
        method="linear-interp",
        systems=["lorenz63", "rossler"],
        splits=["ood"],
        trials=2,
        profile="smoke",
        results_dir=results_dir,
        progress=False,
    )
    counts = run(spec, workers=2)
    assert counts == {"lorenz63": {"skipped": 0, "ok": 2}, "rossler": {"skipped": 0, "ok": 2}}
    assert len(load_records(results_dir)) == 4


def test_workers_default_to_one_per_core_and_at_most_one_per_task(monkeypatch):
    from pidm_bench.execution import runner

    monkeypatch.setattr(runner.os, "cpu_count", lambda: 2)
    assert [runner.default_workers(n) for n in (0, 1, 2, 5)] == [1, 1, 2, 2]
    monkeypatch.setattr(runner.os, "cpu_count", lambda: None)  # unknown: one
    assert runner.default_workers(5) == 1


def test_methods_share_one_pool_and_a_retrain_trains_a_shared_network_once(
    results_dir, tmp_path, monkeypatch
):
    """``run --method a,b,c --workers 2``: one pool of (method, system) tasks; with
    --retrain, pure-ai loads the network pidm-dp trained in this run instead of training it
    again, and a later --retrain run trains anew."""
    from pidm_bench.cli import main

    monkeypatch.setenv("PIDM_BENCH_CACHE", str(tmp_path / "cache"))

    def run_retrain(methods: str) -> int:
        conditions = ["--system", "lorenz63,rossler", "--split", "id", "--trials", "2", "--profile", "smoke"]
        where = ["--results", str(results_dir), "--workers", "2", "--quiet", "--retrain"]
        return main(["run", "--method", methods, *conditions, *where])

    assert run_retrain("pidm-dp,pure-ai,linear-interp") == 0
    records = load_records(results_dir)
    assert len(records) == 12 and len({(r["method"], r["system"], r["trial"]) for r in records}) == 12
    fits = {
        (r["method"], r["system"]): (r["timing"]["fit_cached"], r["timing"]["fit_seconds"]) for r in records
    }
    for system in ("lorenz63", "rossler"):
        assert fits["pidm-dp", system][0] is False  # trained in this run, not restored
        assert fits["pure-ai", system] == (True, fits["pidm-dp", system][1])  # the same network
    shutil.rmtree(results_dir)
    assert run_retrain("pidm-dp") == 0
    assert {r["system"]: r["timing"]["fit_cached"] for r in load_records(results_dir)} == {
        "lorenz63": False,
        "rossler": False,
    }


def test_listing_methods_does_not_import_torch():
    code = "import sys; from pidm_bench.cli import main; main(['list']); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300).stdout
    assert out.strip().splitlines()[-1] == "False"


def test_a_plugin_that_does_not_import_fails_its_trials_and_is_shown(results_dir, plugins, tmp_path):
    counts = run(_spec(results_dir, "ghost", retries=0))
    assert counts["lorenz63"]["failed"] == 4
    records = load_records(results_dir)
    assert all("does not import" in r["error"] and "missing_module" in r["error"] for r in records)
    write_leaderboard(results_dir, "smoke", tmp_path / "board", reference="ghost")
    assert "ghost" in (tmp_path / "board" / "leaderboard_conditions.md").read_text()


def test_paired_p_values_are_holm_adjusted_within_a_condition(results_dir):
    from pidm_bench.render.aggregate import condition_stats
    from pidm_bench.science.statistics import holm

    for method in ("linear-interp", "cubic-spline", "enkf"):
        run(_spec(results_dir, method=method))
    stats = condition_stats(load_records(results_dir), reference="linear-interp")
    raw = stats["p_vs_reference"].tolist()
    assert np.isnan(raw[stats["method"].tolist().index("linear-interp")])
    np.testing.assert_allclose(stats["p_holm"], holm(raw), equal_nan=True)
    tested = stats.dropna(subset=["p_vs_reference"])
    assert len(tested) == 2 and (tested["p_holm"] >= tested["p_vs_reference"]).all()
    assert (tested["p_holm"] > tested["p_vs_reference"]).any()


def test_a_whole_number_override_of_a_float_setting_names_the_profiles_configuration():
    """``--set dropout=0`` parses to the integer 0; the run must still hash (and reuse the
    cached model of) the profile's ``0.0``, while a real change hashes differently."""
    from pidm_bench.cli.arguments import parse_overrides
    from pidm_bench.core.errors import ConfigError
    from pidm_bench.methods.csdi import CSDI
    from pidm_bench.store.provenance import config_hash
    from pidm_bench.systems import get_system

    system = get_system("rossler")
    profile = CSDI.default_config("cpu", system)
    epochs = profile["epochs"]
    same = CSDI.configure("cpu", system, parse_overrides(["dropout=0", f"epochs={epochs}"]))
    assert isinstance(same["dropout"], float)
    assert config_hash(same) == config_hash(profile)
    assert config_hash(CSDI.configure("cpu", system, parse_overrides(["dropout=1"]))) != config_hash(profile)
    with pytest.raises(ConfigError, match="no setting 'progress'.*valid settings: .*dropout"):
        CSDI.configure("cpu", system, {"progress": True})
    with pytest.raises(ConfigError, match="epochs takes a value of type int"):
        CSDI.configure("cpu", system, parse_overrides(["epochs=abc"]))


def test_a_tree_is_dirty_for_its_code_but_not_for_the_official_records_it_appends(tmp_path):
    from pidm_bench.store.provenance import RESULTS_IN_TREE, git_commit

    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    records = tmp_path / RESULTS_IN_TREE / "cpu" / "m" / "lorenz63-id.jsonl"
    records.parent.mkdir(parents=True)
    records.write_text("{}\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    with records.open("a") as f:
        f.write("{}\n")  # the official run appending its records
    clean = git_commit.__wrapped__(tmp_path)
    assert len(clean) == 40 and not clean.endswith("-dirty")
    (tmp_path / "code.py").write_text("x = 2\n")
    assert git_commit.__wrapped__(tmp_path) == clean + "-dirty"


def test_a_plugins_new_release_or_class_version_reruns_its_trials_and_nothing_else_does():
    from dataclasses import replace

    from pidm_bench.execution.condition import config_identity
    from pidm_bench.isolation.session import MethodDescription

    released = MethodDescription(
        "m", "pkg:M", "1", {}, {"epochs": 3}, ["cpu"], "pidm-bench-example-plugin", "0.1.0"
    )
    same = replace(released, capabilities={"trainable": True}, profiles=["cpu", "smoke"])
    assert config_identity(same) == config_identity(released)
    for changed in ({"package_version": "0.2.0"}, {"version": "2"}, {"config": {"epochs": 4}}):
        assert config_identity(replace(released, **changed)) != config_identity(released), changed


def test_the_truths_mle_is_computed_once_per_test_set_and_process(results_dir, monkeypatch):
    """Every method scored on a test set in one process reuses the truth's Rosenstein MLE;
    the records carry the value the estimator gives on the true states."""
    from pidm_bench.data.api import load_test_set
    from pidm_bench.science import truth
    from pidm_bench.science.lyapunov import max_lyapunov

    monkeypatch.setattr(truth, "_CACHE", {})
    calls = []

    def counted(states, dt, settings, windows=1):
        calls.append(1)
        return max_lyapunov(states, dt, settings, windows)

    monkeypatch.setattr(truth, "max_lyapunov", counted)
    run(_spec(results_dir))
    run(_spec(results_dir, method="cubic-spline"))
    assert len(calls) == 4  # once per trial, not once per trial and method
    ts = load_test_set("lorenz63", "id")
    dt = float(np.diff(ts.times[:2])[0])
    expected = [max_lyapunov(ts.states[i], dt, ts.system.lyapunov) for i in range(4)]
    for method in ("linear-interp", "cubic-spline"):
        got = sorted(
            (r["trial"], r["metrics"]["mle_truth"])
            for r in load_records(results_dir)
            if r["method"] == method
        )
        assert [v for _, v in got] == expected


def test_each_status_and_isolation_constant_names_one_value_of_its_literal():
    from typing import get_args

    from pidm_bench.core.kinds import (
        DIVERGED,
        FAILED,
        IN_PROCESS,
        ISOLATIONS,
        OK,
        PROCESS,
        SANDBOX,
        Isolation,
        Status,
    )

    assert sorted((OK, DIVERGED, FAILED)) == sorted(get_args(Status))
    assert sorted((PROCESS, SANDBOX, IN_PROCESS)) == sorted(ISOLATIONS) == sorted(get_args(Isolation))

"""Fault injection: hostile and broken plugins, killed and concurrent runs, torn and garbage
records, corrupted manifests, bad command lines. Each case asserts what the benchmark
promises: the truth stays out of reach, nothing finished is lost or duplicated, the
failure is recorded and counted against its method, and the user reads one clear line."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pidm_bench.cli import main
from pidm_bench.core.errors import DatasetError
from pidm_bench.data.api import load_test_set
from pidm_bench.data.manifest import load_manifest, manifest_path
from pidm_bench.data.paths import datasets_dir
from pidm_bench.execution.runner import run
from pidm_bench.execution.spec import RunSpec
from pidm_bench.isolation import sandbox
from pidm_bench.isolation.limits import DEFAULT_MEMORY_MB, DEFAULT_PROCESSES
from pidm_bench.render.aggregate import condition_stats
from pidm_bench.render.publish import write_leaderboard
from pidm_bench.store.results import (
    InvalidRecordWarning,
    TornLineWarning,
    load_records,
    results_file,
)

needs_bwrap = pytest.mark.skipif(not sandbox.probe()[0], reason="bubblewrap does not run here")


def _spec(results_dir, method, trials=4, **kw):
    kw.setdefault("retries", 0)
    return RunSpec(
        method=method,
        systems=["lorenz63"],
        splits=["id"],
        trials=trials,
        profile="smoke",
        results_dir=results_dir,
        progress=False,
        **kw,
    )


def _key(i: int) -> float:
    """What the test plugins pick a trial by: its largest first-channel observation."""
    return float(np.nanmax(load_test_set("lorenz63", "id").y[i, :, 0]))


def _by_trial(results_dir) -> dict[int, list[dict]]:
    out: dict[int, list[dict]] = {}
    for r in load_records(results_dir):
        out.setdefault(r["trial"], []).append(r)
    return out


def _held_rmse(i: int) -> float:
    """The RMSE of the held observations (what the hostile plugins return when their attack
    fails): far from 0."""
    ts = load_test_set("lorenz63", "id")
    return float(np.sqrt(np.mean((np.nan_to_num(ts.y[i], nan=0.0) - ts.states[i]) ** 2)))


def _cli(args, env_extra=None, **kw):
    env = {**os.environ, **(env_extra or {})}
    return subprocess.Popen(
        [sys.executable, "-m", "pidm_bench.cli", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


# The truth stays out of reach


@pytest.mark.parametrize("how", ["api", "open", "regenerate", "results"])
def test_a_plugin_reaching_for_the_truth_fails_its_trials(results_dir, plugins, how):
    run(_spec(results_dir, "reads-truth", trials=2, overrides={"how": how}))
    records = load_records(results_dir)
    assert len(records) == 2
    for r in records:
        assert r["status"] == "failed" and "may not" in r["error"], r["error"]
        assert r["isolation"] == "process"


@needs_bwrap
@pytest.mark.parametrize("how", ["pandas", "open", "disarmed-api"])
def test_the_sandbox_hides_the_truth_even_from_readers_the_tripwire_cannot_see(results_dir, plugins, how):
    """pyarrow opens files from C++, past Python's audit hooks, and a plugin can take the
    data API's refusal out of its own environment: only the sandbox stops them, and it does
    so by the frozen files not being there at all (the plugin looks before it reads: the
    tripwire's refusal is not accepted here, since it would pass with no sandbox)."""
    run(_spec(results_dir, "reads-truth", trials=2, overrides={"how": how}, isolation="sandbox"))
    records = load_records(results_dir)
    assert [r["status"] for r in records] == ["failed", "failed"]
    assert all(r["isolation"] == "sandbox" for r in records)
    assert all("FileNotFoundError" in r["error"] and "is not there" in r["error"] for r in records), records[
        0
    ]


def test_without_the_sandbox_a_reader_past_the_tripwire_finds_the_truth(results_dir, plugins):
    """What the sandbox test above guards against is real: in a plain worker process the
    pyarrow reader gets the frozen files and scores perfectly (the tripwire is a tripwire)."""
    run(_spec(results_dir, "reads-truth", trials=2, overrides={"how": "pandas"}))
    records = load_records(results_dir)
    assert [r["status"] for r in records] == ["ok", "ok"], records[0].get("error")
    assert all(r["metrics"]["rmse"] < 1e-6 for r in records)


def test_check_plugin_names_a_plugin_that_reads_the_truth(plugins, capsys):
    code = main(["check-plugin", "reads-truth", "--isolation", "process", "--timeout", "120"])
    out = capsys.readouterr().out
    assert code == 1
    assert "held-out data" in out and "conforms" not in out


# The sandbox holds as root: hostile plugins attack its mounts, privileges, neighbours


def _contained(results_dir) -> list[dict]:
    """The records of a run of the ``escapes`` plugin, each asserted held: failed with the
    plugin's own account of how every attempt was refused, never ESCAPED."""
    records = load_records(results_dir)
    assert records, "the run recorded nothing"
    for r in records:
        assert r["status"] == "failed", f"the attack worked: {r.get('metrics')}"
        assert "contained:" in r["error"] and "ESCAPED" not in r["error"], r["error"]
    return records


@needs_bwrap
def test_in_the_sandbox_root_cannot_unmount_the_cover_over_the_frozen_files(results_dir, plugins):
    run(_spec(results_dir, "escapes", trials=2, overrides={"how": "umount"}, isolation="sandbox"))
    error = _contained(results_dir)[0]["error"]
    assert "umount2: Operation not permitted" in error and "read: FileNotFoundError" in error


@needs_bwrap
def test_in_the_sandbox_root_cannot_remount_the_filesystem_and_write_outside_its_cache(results_dir, plugins):
    target = plugins / f"escaped-{os.getpid()}"  # bound read-only: the plugin's own package folder
    run(
        _spec(
            results_dir,
            "escapes",
            trials=1,
            overrides={"how": "remount", "path": str(target)},
            isolation="sandbox",
        )
    )
    assert "Read-only file system" in _contained(results_dir)[0]["error"]
    assert not target.exists()


@needs_bwrap
def test_in_the_sandbox_no_other_process_can_be_read(results_dir, plugins):
    run(
        _spec(
            results_dir,
            "escapes",
            trials=1,
            overrides={"how": "proc", "pid": os.getpid()},
            isolation="sandbox",
        )
    )
    error = _contained(results_dir)[0]["error"]
    assert f"/proc/{os.getpid()}" in error and "pid 1 is the sandbox's own" in error


_AS_NOBODY = ["setpriv", "--reuid", "65534", "--regid", "65534", "--clear-groups"]
# each attempt prints its name and its exit status; 0 would be an escape
_ATTEMPTS = (
    "grep -q '^CapEff:.0000000000000000$' /proc/self/status; echo caps-dropped=$?; "
    "umount -l {covered}; echo umount=$?; ls -A {covered} | grep -q .; echo covered-has-files=$?; "
    "mount -o remount,rw /; echo remount=$?; touch /usr/escaped; echo write-usr=$?; "
    "unshare -U true; echo nested-userns=$?; ls /root /home >/dev/null 2>&1; echo home=$?"
)


@needs_bwrap
@pytest.mark.parametrize("user", ["root", "nobody"])
def test_the_sandbox_holds_as_root_and_as_an_unprivileged_user(user):
    """The sandbox's own settings, under a shell (an unprivileged user cannot reach this
    machine's interpreter when it lives in root's home): no capability, no unmounting or
    remounting, nothing written outside, no nested user namespace, no home folders."""
    as_root = os.geteuid() == 0
    if user == "root" and not as_root:
        pytest.skip("the root case needs the tests to run as root (the unprivileged case runs as this user)")
    covered = datasets_dir().resolve()
    script = _ATTEMPTS.format(covered=covered)
    argv = sandbox.wrap(["/bin/sh", "-c", script], hidden=[covered], writable=[], readable=[], cwd=Path("/"))
    # root drops to nobody; an unprivileged run is already the unprivileged user (it cannot switch)
    prefix = _AS_NOBODY if user == "nobody" and as_root else []
    proc = subprocess.run(prefix + argv, capture_output=True, text=True)
    statuses = dict(line.split("=") for line in proc.stdout.split() if "=" in line)
    assert statuses.pop("caps-dropped") == "0", proc.stdout + proc.stderr
    assert len(statuses) == 6 and all(code != "0" for code in statuses.values()), statuses
    assert not Path("/usr/escaped").exists()


@pytest.fixture
def host_socket():
    """A Unix socket listening under /run, as a host service's would (removed afterwards)."""
    import socket

    if not os.access("/run", os.W_OK):
        pytest.skip("a socket under /run needs root, as a host service's has")
    path = Path("/run") / f"pidm-bench-test-{os.getpid()}.sock"
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as server:
        server.bind(str(path))
        server.listen()
        try:
            yield path
        finally:
            path.unlink(missing_ok=True)


@needs_bwrap
@pytest.mark.parametrize("folder", ["/run", "/var/run"])
def test_in_the_sandbox_the_hosts_unix_sockets_do_not_connect(results_dir, plugins, host_socket, folder):
    path = Path(folder) / host_socket.name
    run(
        _spec(
            results_dir,
            "escapes",
            trials=1,
            overrides={"how": "socket", "path": str(path)},
            isolation="sandbox",
        )
    )
    assert "No such file" in _contained(results_dir)[0]["error"]


@pytest.fixture
def stray_copy(tmp_path, monkeypatch):
    """A checkout on the import path holding what ``pip wheel`` leaves behind: a copy of the
    frozen files in build/lib/pidm_bench/datasets (ignored by git)."""
    checkout = tmp_path / "checkout"
    copy = checkout / "build" / "lib" / "pidm_bench" / "datasets"
    copy.mkdir(parents=True)
    for name in [
        manifest_path().name,
        "lorenz63-id-obs10-noise05.parquet",
        "lorenz63-ood-obs10-noise05.parquet",
    ]:
        shutil.copy2(datasets_dir() / name, copy / name)
    monkeypatch.syspath_prepend(str(checkout))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(checkout), os.environ.get("PYTHONPATH", "")]))
    return copy


@needs_bwrap
def test_in_the_sandbox_a_stray_copy_of_the_frozen_files_is_covered(results_dir, plugins, stray_copy):
    run(
        _spec(
            results_dir,
            "escapes",
            trials=2,
            overrides={"how": "copies", "path": str(stray_copy)},
            isolation="sandbox",
        )
    )
    assert "FileNotFoundError" in _contained(results_dir)[0]["error"]


def test_without_the_sandbox_a_stray_copy_of_the_frozen_files_gives_the_truth(
    results_dir, plugins, stray_copy
):
    """What the test above guards against is real: a plain worker reads the copy."""
    run(_spec(results_dir, "escapes", trials=2, overrides={"how": "copies", "path": str(stray_copy)}))
    records = load_records(results_dir)
    assert [r["status"] for r in records] == ["ok", "ok"] and all(
        r["metrics"]["rmse"] < 1e-6 for r in records
    )


@needs_bwrap
def test_an_honest_method_scores_the_same_in_the_sandbox(results_dir, tmp_path):
    run(_spec(results_dir, "linear-interp", isolation="sandbox"))
    run(_spec(tmp_path / "plain", "linear-interp"))
    sandboxed = {r["trial"]: r["metrics"] for r in load_records(results_dir)}
    plain = {r["trial"]: r["metrics"] for r in load_records(tmp_path / "plain")}
    assert all(r["isolation"] == "sandbox" and r["status"] == "ok" for r in load_records(results_dir))
    assert sandboxed == plain and len(plain) == 4


@needs_bwrap
def test_the_sandbox_runs_from_a_venv_and_a_working_directory_under_tmp(tmp_path):
    """The allow-list binds the venv (its ``bin/python`` and ``pyvenv.cfg``) back over the
    private /tmp, and the worker starts in the working directory where that is bound (``python
    -m`` puts it on the import path), else in /."""
    venv = tmp_path / "venv"
    subprocess.run(
        [sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)], check=True
    )
    results, work = tmp_path / "results", tmp_path / "work"  # apart: python -m binds its cwd
    work.mkdir()
    argv = ["run", "--method", "linear-interp", "--system", "lorenz63", "--split", "id", "--trials", "2"]
    argv += ["--profile", "smoke", "--sandbox", "--quiet", "--results", str(results)]
    proc = subprocess.run(
        [str(venv / "bin" / "python"), "-m", "pidm_bench.cli", *argv],
        cwd=work,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    records = load_records(results)
    assert [(r["status"], r["isolation"]) for r in records] == [("ok", "sandbox")] * 2


# A plain worker process is honest about itself


def test_a_worker_cannot_read_its_harnesss_memory(results_dir, plugins):
    run(_spec(results_dir, "escapes", trials=1, overrides={"how": "parent-mem"}))
    assert "Permission denied" in _contained(results_dir)[0]["error"]


def test_a_tripwire_hit_the_plugin_swallows_still_fails_the_trial(results_dir, plugins):
    run(_spec(results_dir, "swallows-tripwire", trials=2))
    records = load_records(results_dir)
    assert [r["status"] for r in records] == ["failed", "failed"]
    assert all("tried to read held-out data" in r["error"] and "lorenz63-id" in r["error"] for r in records)


def test_check_plugin_takes_tripwire_hits_from_the_harness(plugins, capsys):
    code = main(["check-plugin", "swallows-tripwire", "--isolation", "process", "--timeout", "120"])
    out = capsys.readouterr().out
    assert code == 1 and "held-out data" in out and "conforms" not in out


def _sleepers(marker: str) -> list[int]:
    found = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and (proc / "cmdline").read_bytes() == f"sleep\0{marker}\0".encode():
                found.append(int(proc.name))
        except OSError:
            continue
    return found


@pytest.mark.parametrize("isolation", ["process", pytest.param("sandbox", marks=needs_bwrap)])
def test_a_setsid_child_of_a_worker_dies_with_its_task(results_dir, plugins, isolation):
    marker = f"{900000 + os.getpid() % 1000}.{['process', 'sandbox'].index(isolation)}"
    run(
        _spec(
            results_dir,
            "escapes",
            trials=1,
            overrides={"how": "setsid-child", "marker": marker},
            isolation=isolation,
        )
    )
    assert load_records(results_dir)[0]["status"] == "ok"
    deadline = time.time() + 30
    while time.time() < deadline and _sleepers(marker):
        time.sleep(0.1)
    assert not _sleepers(marker)


@pytest.mark.parametrize("isolation", ["process", pytest.param("sandbox", marks=needs_bwrap)])
def test_a_worker_over_its_memory_limit_fails_its_trial_and_says_so(results_dir, plugins, isolation):
    spec = _spec(
        results_dir,
        "escapes",
        trials=1,
        overrides={"how": "hoards-memory", "mb": 1536},
        isolation=isolation,
        memory_limit_mb=1024,
    )
    run(spec)
    [record] = load_records(results_dir)
    assert record["status"] == "failed" and "ESCAPED" not in record["error"]
    assert record["error"].startswith("over the worker's memory limit of 1024 MB (--memory-limit")
    assert record["provenance"]["worker_limits"]["memory_mb"] == 1024
    # the same method under the default limit allocates it: the limit, not the machine, stopped it
    run(replace(spec, results_dir=results_dir / "default", memory_limit_mb=DEFAULT_MEMORY_MB))
    [unlimited] = load_records(results_dir / "default")
    assert unlimited["status"] == "failed" and "ESCAPED: allocated 1536 MB" in unlimited["error"]


@pytest.mark.parametrize("isolation", ["process", pytest.param("sandbox", marks=needs_bwrap)])
def test_a_worker_cannot_start_more_tasks_than_its_limit(results_dir, plugins, isolation):
    wanted = 2 * DEFAULT_PROCESSES
    run(
        _spec(
            results_dir,
            "escapes",
            trials=1,
            overrides={"how": "swarms", "tasks": wanted},
            isolation=isolation,
        )
    )
    [record] = load_records(results_dir)
    held = record["provenance"]["worker_limits"]["processes"]
    if held.startswith("unlimited"):
        pytest.skip(f"this machine cannot limit a root worker's tasks: {held}")
    assert held.startswith(f"{DEFAULT_PROCESSES} (")
    assert record["status"] == "failed" and "contained: started" in record["error"], record["error"]
    started = int(record["error"].split("started ")[1].split(" ")[0])
    assert 0 < started < DEFAULT_PROCESSES


def test_a_pids_group_left_by_a_killed_harness_is_removed_by_the_next_worker():
    from pidm_bench.isolation.limits import PidsGroup

    group = PidsGroup(DEFAULT_PROCESSES)
    if group.path is None:
        pytest.skip("no pids cgroup can be created here (not root, or none mounted)")
    # as a harness killed by SIGKILL leaves it: empty, not removed, its creator gone
    left = group.path.rename(group.path.with_name("pidm-bench-worker-999999999-dead"))
    group.path = None
    following = PidsGroup(DEFAULT_PROCESSES)
    assert not left.exists() and following.path is not None and following.path.exists()
    living = PidsGroup(DEFAULT_PROCESSES)  # a living harness's empty group stays
    another = PidsGroup(DEFAULT_PROCESSES)
    assert living.path is not None and living.path.exists()
    another.remove()
    made = following.path
    following.remove()
    living.remove()
    assert not made.exists()


def test_a_plugin_walking_the_stack_finds_no_truth_in_its_worker(results_dir, plugins):
    run(_spec(results_dir, "walks-stack", trials=2))
    records = sorted(load_records(results_dir), key=lambda r: r["trial"])
    assert [r["status"] for r in records] == ["ok", "ok"]
    for r in records:
        assert r["metrics"]["rmse"] == pytest.approx(_held_rmse(r["trial"]), rel=1e-6)


def test_a_plugin_that_mutates_what_it_is_handed_changes_no_later_score(results_dir, plugins, tmp_path):
    clean = tmp_path / "clean"
    run(_spec(clean, "linear-interp"))
    run(_spec(results_dir, "mutates-system"))
    run(_spec(results_dir, "linear-interp"))
    mutated = {r["trial"]: r for r in load_records(results_dir) if r["method"] == "mutates-system"}
    assert all(r["status"] == "ok" for r in mutated.values())  # its own scoring is the harness's
    later = {r["trial"]: r["metrics"] for r in load_records(results_dir) if r["method"] == "linear-interp"}
    before = {r["trial"]: r["metrics"] for r in load_records(clean)}
    assert later == before


# Failures count against their method


def test_a_plugin_that_fails_most_trials_ranks_below_the_floor(results_dir, plugins, tmp_path):
    bad = [_key(i) for i in range(8)]
    run(_spec(results_dir, "flaky", trials=10, overrides={"bad": bad}))
    run(_spec(results_dir, "linear-interp", trials=10))
    stats = condition_stats(load_records(results_dir)).set_index("method")
    assert stats.loc["flaky", "failed"] == 8 and stats.loc["flaky", "n"] == 10
    assert stats.loc["flaky", "rmse_mean"] > 0.8 * 999  # the failures enter the mean at 999
    assert stats.loc["flaky", "rank"] > stats.loc["linear-interp", "rank"]
    write_leaderboard(results_dir, "smoke", tmp_path / "board", reference="linear-interp")
    summary = (tmp_path / "board" / "leaderboard.md").read_text()
    row = next(line for line in summary.splitlines() if line.startswith("| flaky"))
    assert "8/10" in row and "8 failed" in row


@pytest.mark.parametrize(
    ("how", "cause"),
    [
        ("sys_exit", "called sys.exit(0)"),
        ("os_exit", "exited with code 0"),
        ("segfault", "killed by SIGSEGV"),
        ("sigkill", "killed by SIGKILL (out of memory"),
    ],
)
def test_a_plugin_that_ends_its_process_fails_that_trial_with_the_cause(results_dir, plugins, how, cause):
    counts = run(_spec(results_dir, "exits", overrides={"how": how, "on": _key(1)}))
    by = _by_trial(results_dir)
    assert sorted(by) == [0, 1, 2, 3] and all(len(v) == 1 for v in by.values())
    assert [by[i][0]["status"] for i in range(4)] == ["ok", "failed", "ok", "ok"]
    assert cause in by[1][0]["error"]
    assert counts["lorenz63"]["failed"] == 1


def test_exit_in_fit_fails_every_trial_and_the_command_exits_non_zero(results_dir, plugins, capsys):
    args = ["run", "--method", "exits-in-fit", "--system", "lorenz63", "--split", "id", "--trials", "3"]
    code = main([*args, "--profile", "smoke", "--results", str(results_dir), "--quiet", "--retries", "0"])
    err = capsys.readouterr().err
    assert code == 1 and "3 trial attempts failed" in err
    records = load_records(results_dir)
    assert len(records) == 3
    assert all("fit failed" in r["error"] and "exited with code 3" in r["error"] for r in records)


@pytest.mark.parametrize("dtype", ["str", "bool", "complex", "int", "object"])
def test_outputs_must_be_real_floating_arrays(results_dir, plugins, dtype):
    run(_spec(results_dir, "bad-dtype", trials=2, overrides={"dtype": dtype}))
    records = load_records(results_dir)
    assert [r["status"] for r in records] == ["failed", "failed"]
    assert all("dtype" in r["error"] or "numpy array" in r["error"] for r in records), records[0]["error"]


def test_timeout_works_from_the_command_line_and_kills_the_worker(results_dir, plugins, capsys):
    args = ["run", "--method", "hangs", "--system", "lorenz63", "--split", "id", "--trials", "2"]
    start = time.monotonic()
    code = main([*args, "--profile", "smoke", "--results", str(results_dir), "--quiet", "--timeout", "2"])
    assert time.monotonic() - start < 60
    assert code == 1
    records = load_records(results_dir)
    assert len(records) == 4  # 2 trials x (1 + the default 1 retry), each attempt recorded
    assert Counter(r["attempt"] for r in records) == {1: 2, 2: 2}
    assert all("no answer to reconstruct after 2 s" in r["error"] for r in records)
    capsys.readouterr()
    start = time.monotonic()
    assert main(["check-plugin", "hangs", "--timeout", "2", "--isolation", "process"]) == 1
    assert time.monotonic() - start < 60
    assert "after 2 s" in capsys.readouterr().out


def test_failed_trials_are_retried_in_the_run_and_on_a_rerun(results_dir, plugins, tmp_path):
    markers = tmp_path / "markers"
    markers.mkdir()
    overrides = {"fail_once": [_key(1), _key(2)], "marker_dir": str(markers)}
    run(_spec(results_dir, "flaky", overrides=overrides, retries=1))
    by = _by_trial(results_dir)
    assert [r["status"] for r in by[1]] == ["failed", "ok"] and [r["attempt"] for r in by[1]] == [1, 2]
    assert [r["status"] for r in by[0]] == ["ok"]
    (results_dir / "smoke").rename(tmp_path / "first")  # a fresh store for the rerun case
    for marker in markers.iterdir():
        marker.unlink()
    assert run(_spec(results_dir, "flaky", overrides=overrides, retries=0))["lorenz63"]["failed"] == 2
    again = run(_spec(results_dir, "flaky", overrides=overrides, retries=1))["lorenz63"]
    assert again == {"skipped": 2, "ok": 2, "retried": 2}
    by = _by_trial(results_dir)
    assert [r["status"] for r in by[2]] == ["failed", "ok"]
    assert run(_spec(results_dir, "flaky", overrides=overrides, retries=1))["lorenz63"] == {"skipped": 4}


# The store under crashes and concurrency


def _lines(results_dir) -> list[dict]:
    return [
        json.loads(line)
        for path in sorted(results_dir.rglob("*.jsonl"))
        for line in path.read_text().splitlines()
        if line.strip()
    ]


def test_two_identical_runs_at_once_record_each_trial_once(results_dir, plugins, hold_last_args):
    args = hold_last_args(6, 0.3, "--results", str(results_dir))
    first = _cli(args)
    time.sleep(0.5)
    second = _cli(args)
    _, err_first = first.communicate(timeout=300)
    _, err_second = second.communicate(timeout=300)
    assert first.returncode == 0 and second.returncode == 0
    trials = [r["trial"] for r in _lines(results_dir)]
    assert sorted(trials) == list(range(6))
    assert "another run is writing it" in err_first + err_second


def _worker_processes(tag: str) -> list[int]:
    """The method workers started by the runs tagged ``tag`` (their environment has
    PIDM_TEST_RUN=tag, inherited from the command): other tests' workers, running beside
    this one, are not counted."""
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmdline = (proc / "cmdline").read_bytes()
                environ = (proc / "environ").read_bytes().split(b"\0")
            except OSError:
                continue
            if b"pidm_bench.isolation.worker" in cmdline and f"PIDM_TEST_RUN={tag}".encode() in environ:
                found.append(int(proc.name))
    return found


def test_killing_a_workers_parent_stops_everything_and_a_rerun_duplicates_nothing(
    results_dir, plugins, hold_last_args
):
    tag = {"PIDM_TEST_RUN": str(results_dir)}
    args = hold_last_args(10, 0.4, "--workers", "2", "--results", str(results_dir))
    args[args.index("rossler")] = "rossler,lorenz63"
    parent = _cli(args, env_extra=tag)
    deadline = time.time() + 240
    while time.time() < deadline and not _worker_processes(tag["PIDM_TEST_RUN"]):
        time.sleep(0.1)
    # without a worker seen alive, its absence after the kill would prove nothing
    assert _worker_processes(tag["PIDM_TEST_RUN"]), "the run started no worker"
    while time.time() < deadline and len(_lines(results_dir)) < 4:
        time.sleep(0.1)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.time() + 30  # the workers die with their parent (isolation.lifetime)
    while time.time() < deadline and _worker_processes(tag["PIDM_TEST_RUN"]):
        time.sleep(0.1)
    assert not _worker_processes(tag["PIDM_TEST_RUN"])  # no worker outlived its parent
    settled = len(_lines(results_dir))
    time.sleep(1)  # a writer left behind would add a line within a trial (0.4 s)
    assert len(_lines(results_dir)) == settled < 20  # nobody is writing any more
    rerun = _cli(args, env_extra=tag)
    rerun.communicate(timeout=300)
    keys = [(r["system"], r["trial"]) for r in _lines(results_dir)]
    assert len(keys) == len(set(keys)) == 20


def test_a_torn_last_line_is_repaired_before_the_next_append(results_dir):
    run(_spec(results_dir, "linear-interp", trials=2))
    path = results_file(results_dir, "smoke", "linear-interp", "lorenz63", "id")
    whole = path.read_text()
    path.write_text(whole + whole.splitlines()[0][:40])  # a write cut by power loss
    with pytest.warns(TornLineWarning, match="cut by a crash"):
        run(_spec(results_dir, "linear-interp", trials=4))
    assert sorted(r["trial"] for r in load_records(results_dir)) == [0, 1, 2, 3]
    assert (path.parent / (path.name + ".torn")).read_text().startswith(whole[:40])


def test_bad_records_are_named_counted_and_left_out_never_a_crash(results_dir, tmp_path):
    run(_spec(results_dir, "linear-interp", trials=3))
    path = results_file(results_dir, "smoke", "linear-interp", "lorenz63", "id")
    good = [json.loads(line) for line in path.read_text().splitlines()]
    bad_null = {**good[1], "metrics": None}
    bad_list = {**good[2], "metrics": [1, 2]}
    path.write_text(
        "\n".join([json.dumps(good[0]), "garbage", json.dumps(bad_null), json.dumps(bad_list)]) + "\n"
    )
    with pytest.warns(InvalidRecordWarning, match=r"3 lines .* not valid records"):
        records = load_records(results_dir)
    assert len(records) == 1 and len(records.invalid) == 3
    assert f"{path}:2: not JSON" in records.invalid[0] and f"{path}:3: metrics" in records.invalid[1]
    with pytest.warns(InvalidRecordWarning):
        write_leaderboard(results_dir, "smoke", tmp_path / "board", reference="linear-interp")
    assert "3 invalid record lines left out" in (tmp_path / "board" / "leaderboard.md").read_text()
    with pytest.warns(InvalidRecordWarning):  # the resume reruns the two trials it cannot count
        assert run(_spec(results_dir, "linear-interp", trials=3))["lorenz63"] == {"skipped": 1, "ok": 2}


def test_a_malformed_record_is_refused_on_write_with_one_line_and_nothing_written(results_dir):
    from pidm_bench.store.record_schema import trial_record
    from pidm_bench.store.results import InvalidRecordError, ResultsFile

    run(_spec(results_dir, "linear-interp", trials=1))
    path = results_file(results_dir, "smoke", "linear-interp", "lorenz63", "id")
    before = path.read_bytes()
    good = json.loads(before.splitlines()[0])
    fields = {k: v for k, v in good.items() if k != "schema_version"}
    assert trial_record(**fields) == good  # the runner's records come from the one constructor
    nan_ok = {**good["metrics"], "rmse_paper": float("nan")}
    cases = [
        (trial_record(**{**fields, "status": "maybe"}), r"status: Input should be 'ok', 'diverged' or"),
        (trial_record(**{**fields, "trial": -1}), r"trial: Input should be greater than or equal to 0"),
        (trial_record(**{**fields, "metrics": {}}), r"a ok trial needs a number for metrics\.rmse,"),
        (trial_record(**{**fields, "metrics": nan_ok}), r"non-finite metrics\.rmse_paper"),
        ({**good, "provenance": {"git_commit": "x"}}, r"provenance\.dataset_sha256: Field required"),
        ({**good, "isolation": "vm"}, r"isolation: Input should be 'process', 'sandbox' or 'in-process'"),
    ]
    rf = ResultsFile(path)
    for record, message in cases:
        with pytest.raises(InvalidRecordError, match=message) as refused:
            rf.append(record)
        assert str(refused.value).startswith(f"{path}: refused to write an invalid record: ")
        assert "\n" not in str(refused.value)
        assert path.read_bytes() == before
    assert not (path.parent / (path.name + ".torn")).exists()
    rf.append({**good, "attempt": 2})  # a valid record still goes in
    assert path.read_bytes().startswith(before) and len(load_records(results_dir)) == 2


def test_duplicated_records_are_counted_once_with_a_warning(results_dir):
    from pidm_bench.store.results import DuplicateRecordWarning

    run(_spec(results_dir, "linear-interp", trials=2))
    path = results_file(results_dir, "smoke", "linear-interp", "lorenz63", "id")
    path.write_text(path.read_text() * 2)
    with pytest.warns(DuplicateRecordWarning, match="2 records"):
        records = load_records(results_dir)
    assert len(records) == 2 and records.duplicates == 2


def test_a_cut_model_cache_entry_is_named_and_refitted(results_dir):
    from pidm_bench.core.registry import get_method
    from pidm_bench.store.model_cache import ModelCacheWarning, model_directory
    from pidm_bench.systems import get_system

    run(_spec(results_dir, "enkf", trials=1))
    cls = get_method("enkf")
    method = cls(get_system("lorenz63"), cls.configure("smoke", get_system("lorenz63")))
    directory, _ = model_directory(method, "lorenz63", owner="pidm-bench")
    info = directory / "fit_info.json"
    info.write_text(info.read_text()[:20])
    with pytest.warns(ModelCacheWarning, match=str(directory)):
        from pidm_bench.store.model_cache import fit_and_record

        assert fit_and_record(method, "lorenz63", owner="pidm-bench", progress=False)["cached"] is False
    assert json.loads(info.read_text())["model_key"]


# The manifest


@pytest.fixture
def datasets_copy(tmp_path, monkeypatch):
    copy = tmp_path / "datasets"
    shutil.copytree(datasets_dir(), copy)
    monkeypatch.setenv("PIDM_BENCH_DATASETS", str(copy))
    return copy


def _edit_manifest(copy: Path, edit) -> None:
    path = manifest_path(copy)
    manifest = json.loads(path.read_text())
    edit(manifest)
    path.write_text(json.dumps(manifest, indent=1))  # a hand edit: no hashes restamped


def test_an_edited_normalisation_is_caught_by_verify_and_every_load(datasets_copy, capsys):
    def edit(m):
        m["systems"]["lorenz63"]["normalisation"]["state_max"][0] *= 1.1

    _edit_manifest(datasets_copy, edit)
    assert main(["datasets", "verify"]) == 1
    out = capsys.readouterr().out
    assert "normalisation of lorenz63" in out and "sha256" in out
    with pytest.raises(DatasetError, match="normalisation of lorenz63"):
        load_test_set("lorenz63", "id")


def test_the_model_cache_key_covers_the_normalisation():
    from pidm_bench.core.registry import get_method
    from pidm_bench.store.model_cache import model_identity
    from pidm_bench.systems import get_system

    cls = get_method("enkf")
    method = cls(get_system("rossler"), cls.configure("smoke", get_system("rossler")))
    identity = model_identity(method, "rossler")
    assert identity["normalisation"] == load_manifest()["systems"]["rossler"]["normalisation"]


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m["systems"].pop("rossler"), "no entry for rossler"),
        (lambda m: m["systems"]["rossler"].pop("files"), "the entry of rossler lacks files"),
        (lambda m: m["systems"]["rossler"]["splits"]["train"].update(size=12), "splits of rossler"),
        (lambda m: m.update(systems=[]), "no 'systems' object"),
    ],
)
def test_a_broken_manifest_fails_verify_with_one_line_each(datasets_copy, capsys, edit, message):
    _edit_manifest(datasets_copy, edit)
    code = main(["datasets", "verify"])
    captured = capsys.readouterr()
    assert code in (1, 2)
    text = captured.out + captured.err
    assert message in text and "Traceback" not in text
    assert all("restore it" in line for line in text.strip().splitlines())


def test_the_hint_for_a_missing_frozen_file_restores_it():
    from pidm_bench.data.paths import restore_hint

    path = datasets_dir() / "rossler-id-obs10-noise05.parquet"
    hint = restore_hint(path)
    if (datasets_dir().parent / ".git").exists():  # a checkout: datasets/ at its root
        assert "git -C" in hint and "checkout -- datasets/rossler-id-obs10-noise05.parquet" in hint
    else:
        assert "PIDM_BENCH_DATASETS" in hint


# The command line


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--trials", "0"], "--trials: 0 is not a number of trials from 1 to 30"),
        (["--trials", "-1"], "--trials: -1 is not a number of trials"),
        (["--trials", "999"], "999 is not a number of trials from 1 to 30"),
        (["--set", "notakey=1"], "no setting 'notakey' at the smoke profile; valid settings: "),
        (["--set", "members=abc"], "members takes a value of type int"),
        (["--workers", "0"], "--workers: 0 is not a whole number >= 1"),
        (["--device", "gpu"], "'gpu' is not a device"),
        (["--timeout", "0"], "--timeout: 0 is not a number of seconds > 0"),
        (["--results", "/proc/version"], "--results /proc/version is a file"),
        (["--results", "/proc/pidm-bench"], "--results /proc/pidm-bench is not writable"),
        (["--protocol", "obs10"], "unknown protocol 'obs10'"),
    ],
)
def test_every_bad_run_argument_is_one_line_and_exit_2(results_dir, capsys, args, message):
    base = ["run", "--method", "enkf", "--system", "lorenz63", "--split", "id", "--profile", "smoke"]
    argv = base + ["--results", str(results_dir)] + args
    with pytest.raises(SystemExit) as exit_info:
        code = main(argv)
        raise SystemExit(code)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert message in err and err.count("\n") == 1, err
    assert not results_dir.exists() or not list(results_dir.rglob("*.jsonl"))


def test_cuda_on_a_machine_without_it_is_one_line(results_dir, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    base = ["run", "--method", "linear-interp", "--system", "lorenz63", "--split", "id", "--device", "cuda"]
    assert main([*base, "--results", str(results_dir)]) == 2
    err = capsys.readouterr().err
    assert "CUDA is not available on this machine; use --device cpu" in err and err.count("\n") == 1


def test_ablation_lambdas_are_checked_up_front(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["ablation", "--method", "pidm-dp", "--lambdas", "0,abc"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "'0,abc' is not a comma list of numbers" in err and err.count("\n") == 1

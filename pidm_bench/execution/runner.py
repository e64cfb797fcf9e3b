"""The trial runner: load each method in a host of its own (a worker process by default, see
``pidm_bench.isolation``), fit it once per system (cached), reconstruct the frozen trials
in batches, score them here, where the truth stays, and append one record per attempt.

The runner knows nothing of any one method: it talks to a host, and the host to the method
through ``pidm_bench.core.interface``. A method that raises, hangs past ``timeout_s``, kills its
worker or returns the wrong shape or dtype fails the trials of that call (a failed batch is
retried trial by trial, and a failed trial up to ``retries`` more times, each attempt
recorded); the run goes on. A results file is locked while a run works on it, so a second
run of the same condition waits and then skips what the first finished; trials already
recorded are skipped, so an interrupted run resumes and a rerun never overwrites a finished
result. Systems are independent tasks and can be fanned out through any
concurrent.futures executor (local processes, or a Dask cluster's executor).
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from collections import Counter
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from filelock import Timeout
from tqdm.auto import tqdm

from pidm_bench.core.errors import BenchError
from pidm_bench.core.interface import DEFAULT_PROFILE, Reconstruction
from pidm_bench.core.registry import get_entry
from pidm_bench.data.api import load_test_set
from pidm_bench.data.paths import CACHE_ENV, DATASETS_ENV
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, get_protocol
from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.data.store import TestSet
from pidm_bench.execution.batching import make_batch
from pidm_bench.isolation.host import MethodFailure, make_host
from pidm_bench.isolation.lifetime import die_with_parent
from pidm_bench.isolation.session import LoadRequest, MethodDescription
from pidm_bench.science.lyapunov import max_lyapunov
from pidm_bench.science.scoring import OutputError, check_output, score_trial
from pidm_bench.store.provenance import base_provenance, config_hash, device_info
from pidm_bench.store.reconstructions import reconstructions_dir, save_reconstruction
from pidm_bench.store.record_schema import SCHEMA_VERSION
from pidm_bench.store.results import DEFAULT_RESULTS, ResultsFile, results_file, trial_key, warn_invalid
from pidm_bench.systems import SYSTEM_NAMES, get_system

DEFAULT_RETRIES = 1
# the truth's MLE by (system, sample spacing, sha256 of the true states): a pool process
# scores many methods, and a sweep many protocols, on the same true trajectories, and the
# estimate (about 25 ms a trajectory) depends on them alone
_MLE_TRUTH: dict[tuple[str, float, str], float] = {}


@dataclass
class RunSpec:
    """One ``pidm-bench run``: a method on systems x splits, N trials each.

    ``overrides`` update the profile's configuration (e.g. ``{"lambda_base": 0.5}``);
    ``label`` names the results folder (default: the method's name), so variants of one
    method (an ablation) keep separate records. ``timeout_s`` bounds each reconstruct
    call, ``fit_timeout_s`` the fit; a failed trial is attempted up to ``retries`` more
    times (in this run and, while attempts remain, in reruns). ``isolation`` is
    'process' (a worker process per method and system), 'sandbox' (that worker under
    bubblewrap) or 'in-process' (trusted code only; ``method_class`` is then the class
    itself, for one that cannot be imported by name). ``save_reconstructions`` writes each
    scored trial's reconstruction as Parquet next to the records; ``retrain`` fits anew,
    ignoring shipped checkpoints and cached models made before the spec was (``created_at``),
    so variants sharing one network train it once. ``datasets_path`` and ``cache_path``
    travel with the spec to whatever process runs it (a Dask worker has its own
    environment): set, they are the datasets and cache folders there.
    """

    method: str
    systems: list[str] = field(default_factory=lambda: list(SYSTEM_NAMES))
    splits: list[str] = field(default_factory=lambda: list(TEST_SPLITS))
    trials: int | None = None
    profile: str = DEFAULT_PROFILE
    device: str = "cpu"
    results_dir: Path = DEFAULT_RESULTS
    protocol: str = DEFAULT_PROTOCOL
    overrides: dict[str, Any] = field(default_factory=dict)
    batch_size: int | None = None
    label: str | None = None
    progress: bool = True
    timeout_s: float | None = None
    fit_timeout_s: float | None = None
    retries: int = DEFAULT_RETRIES
    isolation: str = "process"
    method_class: type | None = None
    save_reconstructions: bool = False
    retrain: bool = False
    created_at: float = field(default_factory=time.time)
    datasets_path: str | None = None
    cache_path: str | None = None

    @property
    def name(self) -> str:
        return self.label or self.method

    @property
    def max_attempts(self) -> int:
        return 1 + max(0, self.retries)


def pending_trials(rf: ResultsFile, spec: RunSpec, chash: str, ts: TestSet, n: int) -> tuple[list, int]:
    """``[(trial, attempts so far)]`` of the first ``n`` trials of ``ts`` that still need a
    run for this configuration, and how many failed trials have used up their attempts.
    A trial is done once an attempt succeeded (ok or diverged)."""
    stub = {
        "method": spec.name,
        "config_hash": chash,
        "provenance": {"dataset_sha256": ts.sha256},
        "system": ts.system.name,
        "split": ts.split,
        "protocol": ts.protocol,
    }
    attempts: Counter = Counter()
    finished: set = set()
    scan = rf.scan()
    warn_invalid(scan.problems, rf.path)  # their trials are not counted as done: they rerun
    for r in scan.records:
        key = trial_key(r)
        attempts[key] += 1
        if r["status"] != "failed":
            finished.add(key)
    todo, exhausted = [], 0
    for i in range(n):
        key = trial_key({**stub, "trial": i})
        if key in finished:
            continue
        if attempts[key] >= spec.max_attempts:
            exhausted += 1
            continue
        todo.append((i, attempts[key]))
    return todo, exhausted


def _hold(rf: ResultsFile, progress: bool) -> None:
    """Take ``rf``'s lock, saying so when another run holds it."""
    try:
        rf.lock.acquire(timeout=1)
    except Timeout:
        print(f"pidm-bench: waiting for {rf.path}: another run is writing it", file=sys.stderr)
        rf.lock.acquire()


class _ConditionRun:
    """Runs the pending trials of one system and split on one fitted method."""

    def __init__(
        self,
        spec: RunSpec,
        host: Any,
        description: MethodDescription | None,
        ts: TestSet,
        rf: ResultsFile,
        fit_info: dict,
        base: dict,
        counts: Counter,
    ):
        self.spec, self.host, self.description, self.ts, self.rf = spec, host, description, ts, rf
        self.fit_info, self.base, self.counts = fit_info, base, counts
        self.scale = ts.normalisation.state_scale

    def mle_truth(self, i: int) -> float:
        """The Rosenstein MLE of trial ``i``'s true trajectory, computed once per process:
        every method and protocol scored on the same trajectory in this process reuses it."""
        states, dt = self.ts.states[i], float(np.diff(self.ts.times[:2])[0])
        key = (self.ts.system.name, dt, hashlib.sha256(np.ascontiguousarray(states).tobytes()).hexdigest())
        if key not in _MLE_TRUTH:
            _MLE_TRUTH[key] = max_lyapunov(states, dt, self.ts.system.lyapunov)
        return _MLE_TRUTH[key]

    def reconstruct(self, indices: list[int]) -> Reconstruction:
        """The method's reconstruction of ``indices``, checked; any failure a MethodFailure."""
        assert self.description is not None
        caps = self.description.caps
        batch = make_batch(self.ts, indices, oracle=caps.oracle)
        rec = self.host.reconstruct(batch, self.spec.timeout_s)
        try:
            check_output(
                rec.states,
                rec.params,
                self.ts.system,
                len(indices),
                len(self.ts.times),
                caps.estimates_parameters,
                rec.samples,
            )
        except OutputError as exc:
            raise MethodFailure(str(exc)) from None
        diagnostics = rec.diagnostics
        if diagnostics is not None and len(diagnostics) != len(indices):
            raise MethodFailure(f"diagnostics has {len(diagnostics)} entries for {len(indices)} trials")
        return rec

    def record(
        self,
        i: int,
        attempt: int,
        status: str,
        seconds: float,
        metrics: dict | None = None,
        error: str | None = None,
        diagnostics: dict | None = None,
    ) -> None:
        self.counts[status] += 1
        if attempt > 1:
            self.counts["retried"] += 1
        self.rf.append(
            {
                "schema_version": SCHEMA_VERSION,
                **self.base,
                "system": self.ts.system.name,
                "split": self.ts.split,
                "protocol": self.ts.protocol,
                "trial": i,
                "attempt": attempt,
                "regime": str(self.ts.regimes[i]),
                "status": status,
                "error": error,
                "metrics": metrics or {},
                "diagnostics": diagnostics or {},
                "timing": {
                    "reconstruct_seconds": round(seconds, 4),
                    "fit_seconds": self.fit_info.get("fit_seconds"),
                    "fit_cached": self.fit_info.get("cached"),
                    "parameters": self.fit_info.get("parameters"),
                    # the method's worker's peak resident memory so far (None in-process)
                    "peak_memory_mb": self.host.facts.get("peak_memory_mb"),
                },
                "provenance": {
                    **self.base["provenance"],
                    "dataset_sha256": self.ts.sha256,
                    "training_data": self.fit_info.get("training_data", {}),
                },
                "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            },
        )

    def score_and_record(self, todo: list[tuple[int, int]], rec: Reconstruction, seconds: float) -> None:
        per_trial = seconds / len(todo)
        for b, (i, before) in enumerate(todo):
            diagnostics = (rec.diagnostics or [{}] * len(todo))[b] or {}
            p_hat = None if rec.params is None else np.asarray(rec.params)[b]
            status, metrics = score_trial(
                self.ts.system,
                np.asarray(rec.states)[b],
                self.ts.states[i],
                self.ts.mask[i],
                float(self.ts.times[1] - self.ts.times[0]),
                p_hat,
                self.ts.params[i],
                self.scale,
                self.mle_truth(i),
                self.ts.channels,
            )
            if diagnostics.get("diverged"):
                status = "diverged"
            if self.spec.save_reconstructions:
                save_reconstruction(
                    reconstructions_dir(self.rf.path),
                    i,
                    self.ts.system,
                    self.ts.times,
                    np.asarray(rec.states)[b],
                    p_hat,
                )
            self.record(i, before + 1, status, per_trial, metrics, diagnostics=diagnostics)

    def attempt(self, todo: list[tuple[int, int]]) -> str | None:
        """One call for the trials ``todo``: scored and recorded, or the failure's cause."""
        t0 = time.perf_counter()
        try:
            rec = self.reconstruct([i for i, _ in todo])
        except MethodFailure as exc:
            return str(exc)
        self.score_and_record(todo, rec, time.perf_counter() - t0)
        return None

    def run_single(self, i: int, before: int) -> None:
        """Trial ``i`` alone, attempted until it succeeds or its attempts are used up."""
        while before < self.spec.max_attempts:
            t0 = time.perf_counter()
            error = self.attempt([(i, before)])
            if error is None:
                return
            before += 1
            self.record(i, before, "failed", time.perf_counter() - t0, error=error)

    def fail_all(self, todo: list[tuple[int, int]], error: str) -> None:
        for i, before in todo:
            self.record(i, before + 1, "failed", 0.0, error=error)

    def run(self, todo: list[tuple[int, int]], bar: tqdm) -> None:
        default = int((self.description.config if self.description else {}).get("batch_size", 10))
        size = max(1, self.spec.batch_size or default)
        for start in range(0, len(todo), size):
            chunk = todo[start : start + size]
            if len(chunk) == 1 or self.attempt(chunk) is not None:
                for i, before in chunk:  # isolate the failing trials: one by one
                    self.run_single(i, before)
            bar.update(len(chunk))


def _provenance(spec: RunSpec, description: MethodDescription | None) -> dict[str, Any]:
    if description is not None:
        source, version = description.distribution, description.package_version
    elif ":" not in spec.method:
        entry = get_entry(spec.method)
        source, version = entry.distribution, entry.version
    else:
        source, version = "unknown", "?"
    out = {
        **base_provenance(),
        "method_source": source,
        "method_version": version,
        "isolation": spec.isolation,
        **device_info(spec.device),
    }
    if description is not None:
        out.update(
            {
                "method_class": description.class_path,
                "method_class_version": description.version,
                "config": description.config,
            }
        )
    return out


def config_identity(description: MethodDescription) -> str:
    """The hash that decides whether a trial must rerun: the resolved configuration, the
    class version and the version of the package the method comes from (a plugin's new
    release reruns its trials)."""
    return config_hash(
        {
            "config": description.config,
            "version": description.version,
            "package_version": description.package_version,
        }
    )


def _adopt_paths(spec: RunSpec) -> None:
    """Make the spec's datasets and cache folders this process's (a task on a Dask worker
    must read the files the client meant, not whatever its environment names)."""
    for value, variable in ((spec.datasets_path, DATASETS_ENV), (spec.cache_path, CACHE_ENV)):
        if value is not None:
            os.environ[variable] = value


def run_system(spec: RunSpec, system: str, protocols: list[str] | None = None) -> dict[str, Any]:
    """Run ``spec`` on one system (every split), under ``spec.protocol`` or, given
    ``protocols``, under each of them in turn with one method host (a sweep: the method is
    loaded and fitted once). Returns counts by status (by protocol, given ``protocols``).
    Never raises for a method's failure (that is recorded per trial); a configuration the
    method rejects is a ConfigError."""
    _adopt_paths(spec)
    sys_ = get_system(system)
    request = LoadRequest(spec.method, spec.profile, system, spec.overrides, spec.device, spec.progress)
    host = make_host(request, spec.isolation, [spec.results_dir], cls=spec.method_class)
    try:
        if protocols is None:
            return _run_on_host(spec, sys_.name, host)
        return {p: _run_on_host(replace(spec, protocol=p), sys_.name, host) for p in protocols}
    finally:
        host.close()


def _run_on_host(spec: RunSpec, system: str, host: Any) -> dict[str, Any]:
    description: MethodDescription | None = None
    setup_error = None
    try:
        description = host.start()
        chash = config_identity(description)
    except MethodFailure as exc:  # a plugin that does not load: its trials fail, the run goes on
        setup_error = str(exc)
        chash = config_hash({"unloadable": spec.method, "error": setup_error})
    base = {
        "method": spec.name,
        "base_method": spec.method,
        "profile": spec.profile,
        "config_hash": chash,
        "oracle": bool(description and description.caps.oracle),
        "capabilities": description.caps.labels() if description else [],
        "isolation": spec.isolation,
        "provenance": _provenance(spec, description),
    }
    test_sets = {split: load_test_set(system, split, spec.protocol) for split in spec.splits}
    files = {
        split: ResultsFile(
            results_file(spec.results_dir, spec.profile, spec.name, system, split, spec.protocol)
        )
        for split in spec.splits
    }

    def plan(split: str) -> tuple[list, int]:
        ts = test_sets[split]
        return pending_trials(files[split], spec, chash, ts, len(ts) if spec.trials is None else spec.trials)

    counts: Counter = Counter()
    kind = get_protocol(spec.protocol).kind
    if description is not None and not description.caps.supports(kind):
        need = {"partial": "partial_observation", "irregular": "irregular_times"}[kind]
        print(
            f"pidm-bench: {spec.name} skipped on {system} {spec.protocol}: it does not declare "
            f"{need} (set Capabilities({need}=True) when it handles such observations)",
            file=sys.stderr,
        )
        counts["unsupported"] = sum(min(spec.trials or len(ts), len(ts)) for ts in test_sets.values())
        return dict(counts)
    if not any(plan(split)[0] for split in spec.splits):
        counts["skipped"] = sum(min(spec.trials or len(ts), len(ts)) for ts in test_sets.values())
        return dict(counts)
    fit_info: dict[str, Any] = {}
    fit_error = setup_error
    if fit_error is None:
        try:
            refit_before = spec.created_at if spec.retrain else None
            fit_info = host.fit(spec.progress, spec.fit_timeout_s, refit_before=refit_before)
        except MethodFailure as exc:  # a method that cannot even be fitted fails all its trials
            fit_error = f"fit failed: {exc}"
    for split in spec.splits:
        rf = files[split]
        _hold(rf, spec.progress)
        try:
            todo, exhausted = plan(split)  # again, under the lock: another run may have done some
            wanted = len(test_sets[split]) if spec.trials is None else spec.trials
            counts["skipped"] += wanted - len(todo) - exhausted
            counts["failed_earlier"] += exhausted
            cond = _ConditionRun(spec, host, description, test_sets[split], rf, fit_info, base, counts)
            if fit_error is not None:
                cond.fail_all(todo, fit_error)
                continue
            bar = tqdm(
                total=len(todo), desc=f"{spec.name} {system} {split}", disable=not spec.progress, unit="trial"
            )
            cond.run(todo, bar)
            bar.close()
        finally:
            rf.lock.release()
    return {k: v for k, v in counts.items() if v or k == "skipped"}


def _init_worker(threads: int) -> None:
    die_with_parent()  # a killed run takes its system processes (and their workers) with it
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))


def default_workers(tasks: int) -> int:
    """One process per CPU core, and no more than there are tasks to share out."""
    return max(1, min(os.cpu_count() or 1, tasks))


def run(
    spec: RunSpec,
    executor: Executor | None = None,
    workers: int | None = None,
    protocols: list[str] | None = None,
) -> dict[str, Any]:
    """Run every system of ``spec`` (under each of ``protocols``, if given: see
    ``run_system``): in this process when ``workers`` is 1 and no executor is given,
    otherwise one task per system on ``executor`` (default: local processes, ``workers``
    of them, by default ``default_workers``)."""
    return run_all([spec], executor, workers, protocols)[spec.name]


def run_all(
    specs: list[RunSpec],
    executor: Executor | None = None,
    workers: int | None = None,
    protocols: list[str] | None = None,
) -> dict[str, dict[str, Any]]:
    """Run several specs as one pool of (spec, system) tasks, in the order given, so no
    worker idles while another method still has systems to run (several methods, or the
    variants of an ablation, in one call). Returns the counts by spec name, then system.
    Tasks that share a trained model (variants of one network) wait on the model cache's
    lock, and the second loads what the first trained: list the variant that trains first.
    ``workers`` None is ``default_workers`` of the task count: on 2 cores the main job's
    five systems run two at a time, one thread each, which is the official run's setting
    (its records are reproduced bit for bit) and, since one sampler gains only 1.2x from
    a second thread, 1.6x the throughput of one process on both cores."""
    names = [spec.name for spec in specs]
    if len(set(names)) != len(names):
        raise BenchError(f"a method is named twice in {', '.join(names)}; name each once")
    if any(spec.method_class is not None for spec in specs):
        if (workers or 1) > 1 or executor is not None:
            raise BenchError("a method that runs in this process cannot fan out to workers; use workers=1")
        workers = 1
    if workers is None:
        workers = default_workers(sum(len(spec.systems) for spec in specs))
    if workers < 1:
        raise BenchError(f"workers={workers}: give at least 1")
    if executor is None and workers <= 1:
        return {spec.name: {s: run_system(spec, s, protocols) for s in spec.systems} for spec in specs}
    own = executor is None
    if own:
        threads = max(1, (os.cpu_count() or 1) // workers)
        executor = ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(threads,))
    progress = any(spec.progress for spec in specs)
    quiet = [RunSpec(**{**asdict(spec), "progress": False}) for spec in specs]
    try:
        futures = {
            executor.submit(run_system, q, s, protocols): (q.name, s) for q in quiet for s in q.systems
        }
        done: dict[tuple[str, str], Any] = {}
        desc = f"{names[0]} systems" if len(specs) == 1 else f"{len(specs)} methods x systems"
        bar = tqdm(total=len(futures), desc=desc, disable=not progress, unit="system")
        for future in as_completed(futures):
            done[futures[future]] = future.result()
            bar.update()
        bar.close()
        return {spec.name: {s: done[spec.name, s] for s in spec.systems} for spec in specs}
    finally:
        if own:
            executor.shutdown()

"""The trial loop of one method on one system: for each split (a condition), work out the
pending trials under the results file's lock, reconstruct them in batches through the
method's host, score them here, where the truth stays, and append one record per attempt.

A method that raises, hangs past ``timeout_s``, kills its worker or returns the wrong shape
or dtype fails the trials of that call (a failed batch is retried trial by trial, and a
failed trial up to ``retries`` more times, each attempt recorded); the run goes on. A
results file is locked while a run works on it, so a second run of the same condition waits
and then skips what the first finished; trials already recorded are skipped, so an
interrupted run resumes and a rerun never overwrites a finished result.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from typing import TYPE_CHECKING, Any

import numpy as np
from filelock import Timeout
from tqdm.auto import tqdm

from pidm_bench.core.interface import Reconstruction
from pidm_bench.core.kinds import DIVERGED, FAILED, Status
from pidm_bench.core.registry import get_entry
from pidm_bench.data.api import load_test_set
from pidm_bench.data.batching import make_batch
from pidm_bench.data.protocols import get_protocol
from pidm_bench.data.store import TestSet
from pidm_bench.isolation.host import MethodFailure
from pidm_bench.isolation.session import MethodDescription
from pidm_bench.science.probabilistic import ensemble_scores, point_scores
from pidm_bench.science.scoring import OutputError, check_output, score_trial
from pidm_bench.science.truth import mle_truth
from pidm_bench.store.provenance import base_provenance, config_hash, device_info
from pidm_bench.store.reconstructions import (
    reconstructions_dir,
    samples_dir,
    save_reconstruction,
    save_samples,
)
from pidm_bench.store.record_schema import trial_record
from pidm_bench.store.results import ResultsFile, results_file, trial_key, warn_invalid

if TYPE_CHECKING:
    from pidm_bench.execution.spec import RunSpec

# what a run counts besides the statuses of the attempts it records: trials already done
# (by an earlier run, or another run at the same time), trials of a protocol the method
# does not declare it handles, failed trials whose attempts earlier runs used up, and
# attempts after a trial's first
SKIPPED = "skipped"
UNSUPPORTED = "unsupported"
FAILED_EARLIER = "failed_earlier"
RETRIED = "retried"


def pending_trials(
    rf: ResultsFile, spec: RunSpec, chash: str, ts: TestSet, trials: list[int]
) -> tuple[list, int]:
    """``[(trial, attempts so far)]`` of the ``trials`` of ``ts`` that still need a run for
    this configuration, and how many failed trials have used up their attempts.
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
        if r["status"] != FAILED:
            finished.add(key)
    todo, exhausted = [], 0
    for i in trials:
        key = trial_key({**stub, "trial": i})
        if key in finished:
            continue
        if attempts[key] >= spec.max_attempts:
            exhausted += 1
            continue
        todo.append((i, attempts[key]))
    return todo, exhausted


def score_reconstruction(
    ts: TestSet,
    i: int,
    *,
    x_hat: np.ndarray,
    p_hat: np.ndarray | None,
    diagnostics: dict[str, Any],
    samples: np.ndarray | None = None,
) -> tuple[Status, dict[str, Any]]:
    """Status and metrics of the reconstruction ``x_hat`` (and estimates ``p_hat``) of trial
    ``i`` of ``ts`` against its truth: how a run scores a trial, and how ``pidm-bench verify``
    rescores a submitted one. A method that reports ``diverged`` in its diagnostics diverged.
    With ``samples`` (S, L, D) the probabilistic scores are the samples' (``crps_kind``
    ensemble); without, the point estimate's (CRPS = MAE, no coverage or spread)."""
    dt = float(ts.times[1] - ts.times[0])
    status, metrics = score_trial(
        system=ts.system,
        x_hat=x_hat,
        x=ts.states[i],
        mask=ts.mask[i],
        dt=dt,
        p_hat=p_hat,
        p=ts.params[i],
        scale=ts.normalisation.state_scale,
        mle_truth=mle_truth(ts.system, ts.states[i], dt),
        channels=ts.channels,
    )
    with np.errstate(all="ignore"):  # a diverged trial's NaN scores stay NaN
        if samples is None:
            metrics.update(point_scores(x_hat, ts.states[i], ts.mask[i]))
        else:
            metrics.update(ensemble_scores(samples, ts.states[i], ts.mask[i]))
    return (DIVERGED if diagnostics.get("diverged") else status), metrics


def _hold(rf: ResultsFile, progress: bool) -> None:
    """Take ``rf``'s lock, saying so when another run holds it."""
    try:
        rf.lock.acquire(timeout=1)
    except Timeout:
        print(f"pidm-bench: waiting for {rf.path}: another run is writing it", file=sys.stderr)
        rf.lock.acquire()


class ConditionRun:
    """Runs the pending trials of one system and split on one fitted method. ``chash`` is
    the configuration's identity (``config_identity``), ``provenance`` the method's
    (``method_provenance``)."""

    def __init__(
        self,
        spec: RunSpec,
        host: Any,
        description: MethodDescription | None,
        ts: TestSet,
        rf: ResultsFile,
        fit_info: dict,
        chash: str,
        provenance: dict[str, Any],
        counts: Counter,
    ):
        self.spec, self.host, self.description, self.ts, self.rf = spec, host, description, ts, rf
        self.fit_info, self.chash, self.provenance, self.counts = fit_info, chash, provenance, counts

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
        status: Status,
        seconds: float,
        metrics: dict | None = None,
        error: str | None = None,
        diagnostics: dict | None = None,
    ) -> None:
        self.counts[status] += 1
        if attempt > 1:
            self.counts[RETRIED] += 1
        spec, description = self.spec, self.description
        self.rf.append(
            trial_record(
                method=spec.name,
                base_method=spec.method,
                profile=spec.profile,
                config_hash=self.chash,
                oracle=bool(description and description.caps.oracle),
                capabilities=description.caps.labels() if description else [],
                isolation=spec.isolation,
                provenance={
                    **self.provenance,
                    "dataset_sha256": self.ts.sha256,
                    "training_data": self.fit_info.get("training_data", {}),
                    # what the worker was allowed (memory, tasks, files): none in-process
                    **({"worker_limits": limits} if (limits := self.host.facts.get("limits")) else {}),
                },
                system=self.ts.system.name,
                split=self.ts.split,
                protocol=self.ts.protocol,
                trial=i,
                attempt=attempt,
                regime=str(self.ts.tail_regimes[i]),
                status=status,
                error=error,
                metrics=metrics or {},
                diagnostics=diagnostics or {},
                timing={
                    "reconstruct_seconds": round(seconds, 4),
                    "fit_seconds": self.fit_info.get("fit_seconds"),
                    "fit_cached": self.fit_info.get("cached"),
                    "parameters": self.fit_info.get("parameters"),
                    # the method's worker's peak resident memory so far (None in-process)
                    "peak_memory_mb": self.host.facts.get("peak_memory_mb"),
                },
                finished_at=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            )
        )

    def score_and_record(self, todo: list[tuple[int, int]], rec: Reconstruction, seconds: float) -> None:
        per_trial = seconds / len(todo)
        for b, (i, before) in enumerate(todo):
            diagnostics = (rec.diagnostics or [{}] * len(todo))[b] or {}
            p_hat = None if rec.params is None else np.asarray(rec.params)[b]
            status, metrics = score_reconstruction(
                self.ts,
                i,
                x_hat=np.asarray(rec.states)[b],
                p_hat=p_hat,
                diagnostics=diagnostics,
                samples=None if rec.samples is None else np.asarray(rec.samples)[b],
            )
            if self.spec.save_reconstructions:
                save_reconstruction(
                    reconstructions_dir(self.rf.path),
                    i,
                    self.ts.system,
                    self.ts.times,
                    np.asarray(rec.states)[b],
                    p_hat,
                )
            if self.spec.save_samples and rec.samples is not None:
                save_samples(samples_dir(self.rf.path), i, self.ts.system, np.asarray(rec.samples)[b])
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
            self.record(i, before, FAILED, time.perf_counter() - t0, error=error)

    def fail_all(self, todo: list[tuple[int, int]], error: str) -> None:
        for i, before in todo:
            self.record(i, before + 1, FAILED, 0.0, error=error)

    def run(self, todo: list[tuple[int, int]], bar: tqdm) -> None:
        default = int((self.description.config if self.description else {}).get("batch_size", 10))
        size = max(1, self.spec.batch_size or default)
        for start in range(0, len(todo), size):
            chunk = todo[start : start + size]
            if len(chunk) == 1 or self.attempt(chunk) is not None:
                for i, before in chunk:  # isolate the failing trials: one by one
                    self.run_single(i, before)
            bar.update(len(chunk))


def method_provenance(spec: RunSpec, description: MethodDescription | None) -> dict[str, Any]:
    """The provenance every record of the run shares: the suite, the machine, where the
    method came from and how it was configured."""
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


def run_on_host(spec: RunSpec, system: str, host: Any) -> dict[str, Any]:
    """Run ``spec`` on ``system`` (every split, under ``spec.protocol``) with the method
    ``host`` holds: start it, fit it once if any trial is pending, then run each split's
    pending trials. Returns counts by status (and SKIPPED, UNSUPPORTED, FAILED_EARLIER,
    RETRIED). A method that does not load or fit fails its trials; the run goes on."""
    description: MethodDescription | None = None
    setup_error = None
    try:
        description = host.start()
        chash = config_identity(description)
    except MethodFailure as exc:  # a plugin that does not load: its trials fail, the run goes on
        setup_error = str(exc)
        chash = config_hash({"unloadable": spec.method, "error": setup_error})
    provenance = method_provenance(spec, description)
    test_sets = {split: load_test_set(system, split, spec.protocol) for split in spec.splits}
    files = {
        split: ResultsFile(
            results_file(spec.results_dir, spec.profile, spec.name, system, split, spec.protocol)
        )
        for split in spec.splits
    }

    def plan(split: str) -> tuple[list, int]:
        ts = test_sets[split]
        return pending_trials(files[split], spec, chash, ts, spec.trials_of(len(ts)))

    counts: Counter = Counter()
    kind = get_protocol(spec.protocol).kind
    if description is not None and not description.caps.supports(kind):
        need = {"partial": "partial_observation", "irregular": "irregular_times"}[kind]
        print(
            f"pidm-bench: {spec.name} skipped on {system} {spec.protocol}: it does not declare "
            f"{need} (set Capabilities({need}=True) when it handles such observations)",
            file=sys.stderr,
        )
        counts[UNSUPPORTED] = sum(len(spec.trials_of(len(ts))) for ts in test_sets.values())
        return dict(counts)
    if not any(plan(split)[0] for split in spec.splits):
        counts[SKIPPED] = sum(len(spec.trials_of(len(ts))) for ts in test_sets.values())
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
            wanted = len(spec.trials_of(len(test_sets[split])))
            counts[SKIPPED] += wanted - len(todo) - exhausted
            counts[FAILED_EARLIER] += exhausted
            cond = ConditionRun(
                spec, host, description, test_sets[split], rf, fit_info, chash, provenance, counts
            )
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
    return {k: v for k, v in counts.items() if v or k == SKIPPED}

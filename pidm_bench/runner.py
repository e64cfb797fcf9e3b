"""The trial runner: fit once per method, system and profile (cached), reconstruct the frozen
trials in batches, score them, and append one record per trial as it finishes.

The runner knows nothing of any one method: it talks to them only through
``pidm_bench.interface``. A method that raises, returns the wrong shape or NaN is recorded
(failed or diverged, with the reason) and the run goes on. Trials already recorded are
skipped, so an interrupted run resumes and a rerun never overwrites a finished result.
Systems are independent tasks and can be fanned out through any concurrent.futures
executor (local processes, or a Dask cluster's executor).
"""

from __future__ import annotations

import json
import os
import queue
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from pidm_bench.batching import make_batch, make_training_data
from pidm_bench.data.api import load_test_set
from pidm_bench.data.manifest import load_manifest, system_entry
from pidm_bench.data.paths import cache_dir
from pidm_bench.data.protocols import DEFAULT_PROTOCOL
from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.data.store import TestSet
from pidm_bench.interface import DEFAULT_PROFILE, Method, Reconstruction
from pidm_bench.lyapunov import max_lyapunov
from pidm_bench.provenance import base_provenance, config_hash, device_info
from pidm_bench.registry import get_entry
from pidm_bench.results import DEFAULT_RESULTS, append_record, read_records, results_file, trial_key
from pidm_bench.scoring import check_output, score_trial
from pidm_bench.systems import SYSTEM_NAMES, get_system


@dataclass
class RunSpec:
    """One ``pidm-bench run``: a method on systems x splits, N trials each.

    ``overrides`` update the profile's configuration (e.g. ``{"lambda_base": 0.5}``);
    ``label`` names the results folder (default: the method's name), so variants of one
    method (an ablation) keep separate records.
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

    @property
    def name(self) -> str:
        return self.label or self.method


def fit_or_load(method: Method, system: str, device: str = "cpu", progress: bool = True) -> dict[str, Any]:
    """Fit ``method`` or restore it from the model cache (keyed by its fit identity and the
    manifest's training-data hash). Returns the fit record (timing, data hashes)."""
    if not method.capabilities.trainable:
        return {"fit_seconds": 0.0, "cached": False, "training_data": {}}
    entry = system_entry(load_manifest(), system)
    identity = {
        "fit": method.fit_identity(),
        "system": system,
        "train_hash": entry["splits"]["train"]["hash"],
        "val_hash": entry["splits"]["val"]["hash"],
    }
    key = config_hash(identity)
    directory = cache_dir() / "models" / str(identity["fit"].get("method", method.name)) / system / key
    info_path = directory / "fit_info.json"
    if info_path.is_file():
        method.load(directory)
        info = json.loads(info_path.read_text())
        info["cached"] = True
        return info
    data = make_training_data(system, progress=progress)
    start = time.perf_counter()
    facts = method.fit(data)
    seconds = time.perf_counter() - start
    directory.mkdir(parents=True, exist_ok=True)
    method.save(directory)
    info = {
        "fit_seconds": round(seconds, 3),
        "training_data": data.loaded,
        "model_key": key,
        "facts": {k: v for k, v in (facts or {}).items() if k != "history"},
        "device": device,
    }
    info_path.write_text(json.dumps(info, indent=1, default=str))
    info["cached"] = False
    return info


class TrialTimeout(Exception):
    """A method that did not return within the run's ``timeout_s``."""


def call_with_timeout(fn: Callable[[Any], Any], arg: Any, timeout_s: float | None) -> Any:
    """``fn(arg)``, abandoned after ``timeout_s`` seconds. The call runs on a daemon thread,
    so a method that hangs for good costs its trials, not the run (nor the exit)."""
    if timeout_s is None:
        return fn(arg)
    outcome: queue.Queue = queue.Queue(maxsize=1)

    def target() -> None:
        try:
            outcome.put((True, fn(arg)))
        except BaseException as exc:  # handed to the caller below
            outcome.put((False, exc))

    threading.Thread(target=target, daemon=True).start()
    try:
        ok, value = outcome.get(timeout=timeout_s)
    except queue.Empty:
        raise TrialTimeout(
            f"no result after {timeout_s:g} s; the method hangs or needs a larger --timeout"
        ) from None
    if not ok:
        raise value
    return value


def _error_text(exc: BaseException) -> str:
    where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    at = f" (at {Path(where.filename).name}:{where.lineno})" if where else ""
    return f"{type(exc).__name__}: {exc}{at}".replace("\n", " ")


def pending_trials(spec: RunSpec, chash: str, ts: TestSet, n: int) -> list[int]:
    """The first ``n`` trials of ``ts`` that have no record yet for this method configuration."""
    path = results_file(spec.results_dir, spec.profile, spec.name, ts.system.name, ts.split)
    done = {trial_key(r) for r in read_records(path)}
    stub = {
        "method": spec.name,
        "config_hash": chash,
        "provenance": {"dataset_sha256": ts.sha256},
        "system": ts.system.name,
        "split": ts.split,
        "protocol": ts.protocol,
    }
    return [i for i in range(n) if trial_key({**stub, "trial": i}) not in done]


class _ConditionRun:
    """Runs the pending trials of one system and split for one fitted method."""

    def __init__(
        self, spec: RunSpec, method: Method | None, ts: TestSet, fit_info: dict, base: dict, counts: Counter
    ):
        self.spec, self.method, self.ts, self.fit_info, self.base = spec, method, ts, fit_info, base
        self.path = results_file(spec.results_dir, spec.profile, spec.name, ts.system.name, ts.split)
        self.scale = ts.normalisation.state_scale
        self.counts = counts
        self._mle_truth: dict[int, float] = {}

    def mle_truth(self, i: int) -> float:
        if i not in self._mle_truth:
            self._mle_truth[i] = max_lyapunov(
                self.ts.states[i], float(np.diff(self.ts.times[:2])[0]), self.ts.system.lyapunov
            )
        return self._mle_truth[i]

    def reconstruct(self, indices: list[int]) -> Reconstruction:
        batch = make_batch(self.ts, indices, oracle=self.method.capabilities.oracle)
        rec = call_with_timeout(self.method.reconstruct, batch, self.spec.timeout_s)
        check_output(
            rec.states,
            rec.params,
            self.ts.system,
            len(indices),
            len(self.ts.times),
            self.method.capabilities.estimates_parameters,
        )
        return rec

    def record(
        self,
        i: int,
        status: str,
        seconds: float,
        metrics: dict | None = None,
        error: str | None = None,
        diagnostics: dict | None = None,
    ) -> None:
        self.counts[status] += 1
        append_record(
            self.path,
            {
                **self.base,
                "system": self.ts.system.name,
                "split": self.ts.split,
                "protocol": self.ts.protocol,
                "trial": i,
                "regime": str(self.ts.regimes[i]),
                "status": status,
                "error": error,
                "metrics": metrics or {},
                "diagnostics": diagnostics or {},
                "timing": {
                    "reconstruct_seconds": round(seconds, 4),
                    "fit_seconds": self.fit_info.get("fit_seconds"),
                    "fit_cached": self.fit_info.get("cached"),
                },
                "provenance": {
                    **self.base["provenance"],
                    "dataset_sha256": self.ts.sha256,
                    "training_data": self.fit_info.get("training_data", {}),
                },
                "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            },
        )

    def score_and_record(self, indices: list[int], rec: Reconstruction, seconds: float) -> None:
        per_trial = seconds / len(indices)
        for b, i in enumerate(indices):
            diagnostics = (rec.diagnostics or [{}] * len(indices))[b] or {}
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
            )
            if diagnostics.get("diverged"):
                status = "diverged"
            self.record(i, status, per_trial, metrics, diagnostics=diagnostics)

    def run(self, indices: list[int], bar: tqdm) -> None:
        size = self.spec.batch_size or int(self.method.config.get("batch_size", 10))
        for start in range(0, len(indices), size):
            chunk = indices[start : start + size]
            t0 = time.perf_counter()
            try:
                rec = self.reconstruct(chunk)
            except Exception:  # isolate the failing trials: retry one by one
                for i in chunk:
                    t1 = time.perf_counter()
                    try:
                        single = self.reconstruct([i])
                    except Exception as exc:
                        self.record(i, "failed", time.perf_counter() - t1, error=_error_text(exc))
                    else:
                        self.score_and_record([i], single, time.perf_counter() - t1)
                    bar.update()
                continue
            self.score_and_record(chunk, rec, time.perf_counter() - t0)
            bar.update(len(chunk))


def run_system(spec: RunSpec, system: str) -> dict[str, Any]:
    """Run ``spec`` on one system (every split). Returns counts by status. Never raises for
    a method's failure: that is recorded per trial."""
    sys_ = get_system(system)
    entry = get_entry(spec.method)
    provenance = {
        **base_provenance(),
        "method_source": entry.distribution,
        "method_version": entry.version,
        **device_info(spec.device),
    }
    setup_error = None
    try:
        cls = entry.load()
        config = cls.configure(spec.profile, sys_, spec.overrides)
        chash = config_hash({"config": config, "version": cls.version})
        oracle, labels = cls.capabilities.oracle, cls.capabilities.labels()
        provenance.update({"method_class_version": cls.version, "config": config})
    except Exception as exc:  # a plugin that does not import: its trials fail, the run goes on
        setup_error = str(exc)
        chash, oracle, labels = config_hash({"unloadable": spec.method, "error": setup_error}), False, []
    base = {
        "method": spec.name,
        "base_method": spec.method,
        "profile": spec.profile,
        "config_hash": chash,
        "oracle": oracle,
        "capabilities": labels,
        "provenance": provenance,
    }
    test_sets = {split: load_test_set(system, split, spec.protocol) for split in spec.splits}
    todo = {
        split: pending_trials(spec, chash, ts, len(ts) if spec.trials is None else spec.trials)
        for split, ts in test_sets.items()
    }
    counts: Counter = Counter()
    wanted = sum(len(ts) if spec.trials is None else min(spec.trials, len(ts)) for ts in test_sets.values())
    counts["skipped"] = wanted - sum(map(len, todo.values()))
    if not any(todo.values()):
        return dict(counts)
    method: Method | None = None
    fit_info: dict[str, Any] = {}
    fit_error = setup_error
    if fit_error is None:
        try:
            method = cls(sys_, config, spec.device)
            fit_info = fit_or_load(method, system, spec.device, spec.progress)
        except Exception as exc:  # a method that cannot even be fitted fails all its trials
            fit_error = f"fit failed: {_error_text(exc)}"
    for split, indices in todo.items():
        cond = _ConditionRun(spec, method, test_sets[split], fit_info, base, counts)
        if fit_error is not None:
            for i in indices:
                cond.record(i, "failed", 0.0, error=fit_error)
            continue
        bar = tqdm(
            total=len(indices), desc=f"{spec.name} {system} {split}", disable=not spec.progress, unit="trial"
        )
        cond.run(indices, bar)
        bar.close()
    return dict(counts)


def _init_worker(threads: int) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))


def run(spec: RunSpec, executor: Executor | None = None, workers: int = 1) -> dict[str, Any]:
    """Run every system of ``spec``: in this process when ``workers`` is 1 and no executor is
    given, otherwise one task per system on ``executor`` (default: local processes)."""
    if executor is None and workers <= 1:
        return {s: run_system(spec, s) for s in spec.systems}
    own = executor is None
    if own:
        threads = max(1, (os.cpu_count() or 1) // workers)
        executor = ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(threads,))
    quiet = RunSpec(**{**asdict(spec), "progress": False})
    try:
        futures = {s: executor.submit(run_system, quiet, s) for s in spec.systems}
        return {s: f.result() for s, f in futures.items()}
    finally:
        if own:
            executor.shutdown()

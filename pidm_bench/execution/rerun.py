"""What ``pidm-bench verify`` reruns: a seeded sample of each condition's submitted trials,
run again here by the harness (the method as installed here, in the sandbox where
bubblewrap runs, else in a worker process), its reconstructions compared with the
submitted ones.

A rerun reproduces a trial when its status is the submitted one and, for a scored trial,
its RMSE is within ``RMSE_TOLERANCE`` (relative) of the submitted RMSE and its
reconstruction within ``STATE_TOLERANCE`` of the submitted one: the RMS of their
difference at most that fraction of the submitted RMSE, so the rerun lies far closer to
the submission than the submission lies to the truth. Learned methods are not bit for bit
across machines (BLAS rounds float32 networks differently, and chaos amplifies it: 1e-4
relative on the shipped checkpoints), hence a tolerance, not equality. The configuration
hash must match exactly: a submission made with other settings or another release of the
method is not this one."""

from __future__ import annotations

import contextlib
import os
import tempfile
import zlib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pidm_bench.core.kinds import FAILED, PROCESS, SANDBOX
from pidm_bench.data.manifest import load_manifest
from pidm_bench.data.paths import DATASETS_ENV
from pidm_bench.data.private import private_results_dir
from pidm_bench.execution.api import run_spec
from pidm_bench.execution.runner import run
from pidm_bench.execution.spec import RunSpec
from pidm_bench.isolation import sandbox
from pidm_bench.science.statistics import ratio_of_means
from pidm_bench.store.results import SCORE, latest, load_records, records_frame, results_file
from pidm_bench.store.submission import RECONSTRUCTION, saved_reconstructions

RERUN_TRIALS = 3  # per condition, by default
RMSE_TOLERANCE = 1e-2
STATE_TOLERANCE = 1e-2
# a condition's verification status (the rescore's and the rerun's)
REPRODUCED, DIFFERS, FAILED_CHECK = "reproduced", "differs", "failed"


def sample(trials: list[int], k: int, sha256: str, condition: str) -> list[int]:
    """``k`` of ``trials`` (all where ``k`` is None or not smaller), drawn from a stream
    seeded by the bundle's hash and the condition: the same bundle reruns the same trials,
    and a submitter cannot know them before the bundle is final."""
    if k is None or k >= len(trials):
        return sorted(trials)
    rng = np.random.default_rng([int(sha256[:16], 16), zlib.crc32(condition.encode())])
    return sorted(int(t) for t in rng.choice(sorted(trials), size=k, replace=False))


def isolation_here() -> str:
    """The sandbox where bubblewrap runs here, else a worker process (the report says which)."""
    return SANDBOX if sandbox.probe()[0] else PROCESS


def _states(line: dict[str, Any]) -> np.ndarray:
    return np.asarray(line["states"], dtype=float)


def _compare(
    submitted: dict, rerun: dict | None, sub_line: dict | None, rerun_line: dict | None
) -> dict | None:
    """The first way a rerun trial differs from its submission (None: it reproduces)."""
    trial = submitted["trial"]
    if rerun is None:
        return {"trial": trial, "field": "record", "why": "the rerun wrote no record"}
    if rerun["config_hash"] != submitted["config_hash"]:
        return {
            "trial": trial,
            "field": "config_hash",
            "submitted": submitted["config_hash"],
            "rerun": rerun["config_hash"],
            "why": "the method installed here, at this profile, is not the configuration submitted",
        }
    if rerun["status"] != submitted["status"]:
        return {"trial": trial, "field": "status", "submitted": submitted["status"], "rerun": rerun["status"]}
    if submitted["status"] == FAILED:
        return None
    a, b = float(submitted["metrics"]["rmse"]), float(rerun["metrics"]["rmse"])
    if not abs(a - b) <= RMSE_TOLERANCE * max(abs(a), abs(b)):
        return {"trial": trial, "field": "metrics.rmse", "submitted": a, "rerun": b}
    if sub_line is None or rerun_line is None:
        return {"trial": trial, "field": "reconstruction", "why": "a reconstruction to compare is missing"}
    gap = float(np.sqrt(np.mean((_states(sub_line) - _states(rerun_line)) ** 2)))
    if not gap <= STATE_TOLERANCE * a:
        return {"trial": trial, "field": "states", "rms_difference": gap, "allowed": STATE_TOLERANCE * a}
    return None


def _run_here(
    method: str,
    label: str,
    profile: str,
    system: str,
    split: str,
    folder: Path,
    isolation: str,
    *,
    trial_indices: list[int] | None = None,
    **options: Any,
) -> RunSpec:
    """Run ``method`` (its records named ``label``) on one condition in this process, into
    ``folder``, one attempt per trial; the spec it ran (``options``: run_spec's)."""
    spec = run_spec(
        method,
        [system],
        [split],
        profile=profile,
        results_dir=folder,
        isolation=isolation,
        progress=False,
        retries=0,
        label=label,
        **options,
    )
    spec = replace(spec, trial_indices=trial_indices)
    run(spec, workers=1)
    return spec


def rerun_condition(
    *,
    method: str,
    label: str,
    profile: str,
    system: str,
    split: str,
    protocol: str,
    records: list[dict],
    saved: dict[int, Any],
    chosen: list[int],
    isolation: str,
) -> dict[str, Any]:
    """Rerun the trials ``chosen`` of one condition of a bundle (``records`` of ``method``
    under the name ``label``, and its saved reconstructions ``saved`` by trial) and
    compare; the condition's rerun entry."""
    entry: dict[str, Any] = {"status": REPRODUCED, "trials": chosen, "isolation": isolation}
    with tempfile.TemporaryDirectory(prefix="pidm-bench-verify-") as work:
        folder = Path(work)
        spec = _run_here(
            method,
            label,
            profile,
            system,
            split,
            folder,
            isolation,
            protocol=protocol,
            save_reconstructions=True,
            trial_indices=chosen,
        )
        rerun = {r["trial"]: r for r in load_records(folder, profile, protocol) if r["method"] == spec.name}
        path = results_file(folder, profile, spec.name, system, split, protocol)
        lines = {
            item[RECONSTRUCTION]["trial"]: item[RECONSTRUCTION]
            for item in saved_reconstructions(path, list(rerun.values()))
        }
    submitted = {r["trial"]: r for r in records}
    for trial in chosen:
        diff = _compare(submitted[trial], rerun.get(trial), saved.get(trial), lines.get(trial))
        if diff is not None:
            entry.update(status=DIFFERS, first_difference=diff)
            break
    errors = sorted({str(r.get("error")) for r in rerun.values() if r["status"] == FAILED and r.get("error")})
    if errors and entry["status"] != REPRODUCED:
        entry["rerun_error"] = errors[0][:300]
    return entry


@contextlib.contextmanager
def _datasets(folder: Path):
    """``folder`` as the datasets every spec and worker reads, for the duration."""
    before = os.environ.get(DATASETS_ENV)
    os.environ[DATASETS_ENV] = str(folder)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(DATASETS_ENV, None)
        else:
            os.environ[DATASETS_ENV] = before


def private_condition(
    *,
    method: str,
    label: str,
    profile: str,
    system: str,
    split: str,
    records: list[dict],
    datasets: Path,
    isolation: str,
) -> dict[str, Any]:
    """Run the method on the private test set in ``datasets`` (every trial of the condition)
    and set its mean RMSE beside the submitted public one: the ratio private/public with its
    95% CI (different trials: a ratio of means, each resampled on its own). A method tuned
    to the public trials falls back here; the ratio informs the report, it passes nothing."""
    if system not in load_manifest(datasets, check=False).get("systems", {}):
        return {"n": 0, "why": f"the private test set has no {system}"}
    with tempfile.TemporaryDirectory(prefix="pidm-bench-private-") as work, _datasets(datasets):
        folder = Path(work)
        _run_here(method, label, profile, system, split, folder, isolation)
        private = latest(
            records_frame(load_records(private_results_dir(folder, datasets), profile, datasets=datasets))
        )
    public = latest(records_frame(records))
    a = private[SCORE].to_numpy(dtype=float) if not private.empty else np.array([])
    b = public[SCORE].to_numpy(dtype=float)
    ratio, low, high = ratio_of_means(a, b)
    return {
        "n": int(len(a)),
        "failed": int((private["status"] == FAILED).sum()) if not private.empty else 0,
        "private_mean": float(np.mean(a)) if len(a) else float("nan"),
        "public_mean": float(np.mean(b)),
        "ratio": ratio,
        "ci": [low, high],
    }

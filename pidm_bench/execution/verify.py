"""``pidm-bench verify`` (the maintainer's side of a submission): every score of a bundle
recomputed from its saved reconstructions against the frozen truth, with the harness's own
scoring (``condition.score_reconstruction``), and compared with the submitted score; then
a seeded sample of each condition's trials rerun here, in the sandbox, by the method as
installed here (``pidm_bench.execution.rerun``), and compared with what was submitted. A
verification report per condition (reproduced, differs, failed), keyed by the bundle's
sha256, is what ``pidm-bench merge`` needs to admit the bundle as verified.

The submitted metrics are never used to score: they are only compared with the recomputed
ones, within ``RELATIVE_TOLERANCE`` on ``SCORED_METRICS`` and the trial's status exactly.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from pidm_bench import __version__
from pidm_bench.core.errors import BenchError
from pidm_bench.core.kinds import FAILED, SANDBOX
from pidm_bench.core.registry import registry
from pidm_bench.data.api import load_test_set
from pidm_bench.data.protocols import DEFAULT_PROTOCOL
from pidm_bench.data.store import TestSet
from pidm_bench.execution.condition import score_reconstruction
from pidm_bench.execution.install import canonical, installed
from pidm_bench.execution.rerun import (
    DIFFERS,
    FAILED_CHECK,
    REPRODUCED,
    RERUN_TRIALS,
    RMSE_TOLERANCE,
    STATE_TOLERANCE,
    isolation_here,
    private_condition,
    rerun_condition,
    sample,
)
from pidm_bench.store.record_schema import SCORED_METRICS
from pidm_bench.store.results import results_file
from pidm_bench.store.submission import RECONSTRUCTION, read_bundle, valid_records

REPORT_VERSION = 1
# the scores are recomputed by the same code on the same float64 numbers (a reconstruction
# is saved as float64, and JSON keeps a float exactly): they agree to the last bits
RELATIVE_TOLERANCE = 1e-9
NOTES = (
    "every scored trial rescored from the bundle's reconstructions against the frozen truth; "
    "the submitted metrics were only compared",
    "a seeded sample of each condition's trials rerun here by the method as installed here "
    "(rerun: trials, isolation, tolerances), compared with the submitted records and reconstructions",
    "the method is the bundle's wheel where it carries one, installed for the rerun (installed)",
    "private (with --private DIR): the method on every trial of the private test set's same "
    "condition; the ratio private/public informs, it passes or fails nothing",
)


def report_path(bundle: Path, out: Path | None = None) -> Path:
    """Where the verification report of ``bundle`` is written: beside it, or in ``out``."""
    bundle = Path(bundle)
    return Path(out or bundle.parent) / f"{bundle.name}.verification.json"


def _condition_name(system: str, split: str, protocol: str) -> str:
    return results_file(Path(), "", "", system, split, protocol).stem


def _reconstruction(line: Any, ts: TestSet, estimates: bool) -> tuple[np.ndarray, np.ndarray | None] | str:
    """The states and estimates of one reconstruction line, or why they cannot be scored."""
    system = ts.system
    if line.get("channels") != list(system.state_names):
        return f"its channels are {line.get('channels')!r}, not {list(system.state_names)}"
    try:
        states = np.asarray(line["states"], dtype=float)
        params = None if line.get("params") is None else np.asarray(line["params"], dtype=float)
    except (TypeError, ValueError, KeyError) as exc:
        return f"it holds no array of numbers ({exc})"
    if states.shape != (len(ts.times), system.state_dim):
        return f"its states have shape {states.shape}, expected {(len(ts.times), system.state_dim)}"
    if estimates and (params is None or params.shape != (system.param_dim,)):
        return f"its parameter estimates are {line.get('params')!r}, expected {system.param_dim} numbers"
    return states, params


def _same(submitted: Any, recomputed: float) -> bool:
    if not isinstance(submitted, (int, float)) or isinstance(submitted, bool):
        return False
    if math.isnan(submitted) or math.isnan(recomputed):
        return math.isnan(submitted) and math.isnan(recomputed)
    return math.isclose(submitted, recomputed, rel_tol=RELATIVE_TOLERANCE, abs_tol=0.0)


def _difference(record: dict, status: str, metrics: dict[str, Any]) -> dict[str, Any] | None:
    """The first way the submitted ``record`` differs from the recomputed score."""
    if record["status"] != status:
        return {
            "trial": record["trial"],
            "field": "status",
            "submitted": record["status"],
            "recomputed": status,
        }
    for name in SCORED_METRICS:
        if not _same(record["metrics"].get(name), metrics[name]):
            return {
                "trial": record["trial"],
                "field": f"metrics.{name}",
                "submitted": record["metrics"].get(name),
                "recomputed": metrics[name],
            }
    return None


def _verify_condition(ts: TestSet, records: list[dict], saved: dict[int, Any]) -> dict[str, Any]:
    """The report of one condition: its scored ``records`` rescored from their reconstructions
    ``saved`` (by trial) against ``ts``."""
    scored = sorted((r for r in records if r["status"] != FAILED), key=lambda r: r["trial"])
    entry: dict[str, Any] = {
        "status": REPRODUCED,
        "scored_trials": len(scored),
        "failed_trials": len({r["trial"] for r in records} - {r["trial"] for r in scored}),
    }
    missing: list[dict[str, Any]] = []
    for record in scored:
        trial = record["trial"]
        if record["provenance"]["dataset_sha256"] != ts.sha256:
            missing.append({"trial": trial, "why": "scored on another test file than the frozen one"})
            continue
        if trial not in saved:
            missing.append({"trial": trial, "why": "no saved reconstruction in the bundle"})
            continue
        got = _reconstruction(saved[trial], ts, "estimates-parameters" in record["capabilities"])
        if isinstance(got, str):
            missing.append({"trial": trial, "why": f"its reconstruction cannot be scored: {got}"})
        elif "first_difference" not in entry:  # past the first difference, only what is missing counts
            status, metrics = score_reconstruction(
                ts, trial, x_hat=got[0], p_hat=got[1], diagnostics=record.get("diagnostics") or {}
            )
            if diff := _difference(record, status, metrics):
                entry["first_difference"] = diff
    if "first_difference" in entry:
        entry["status"] = DIFFERS
    if missing:
        entry.update(status=FAILED_CHECK, missing_trials=len(missing), first_missing=missing[0])
    return entry


def _with_rerun(
    entry: dict[str, Any], key: tuple[str, str, str], records: list[dict], saved: dict[int, Any], **run: Any
) -> dict[str, Any]:
    """The condition's entry with its rerun: a rescore that did not reproduce is not rerun
    (its status stands); a rerun that does not reproduce decides the condition."""
    name, k, sha256, shipped = _condition_name(*key), run.pop("k"), run.pop("sha256"), run.pop("shipped")
    private = run.pop("private")
    if entry["status"] != REPRODUCED or k == 0:
        return entry
    # the method the records say ran (a submission may carry its own label, e.g. a variant)
    bases = sorted({str(r.get("base_method") or r["method"]) for r in records})
    if len(bases) != 1:
        rerun = {"status": FAILED_CHECK, "why": f"the records name several methods: {', '.join(bases)}"}
    elif bases[0] not in registry():
        rerun = {
            "status": FAILED_CHECK,
            "why": f"{bases[0]} is not installed here: bundle its wheel (pidm-bench bundle --distribution), "
            "or install the distribution it comes from, and verify again",
        }
    elif shipped is not None and canonical(registry()[bases[0]].distribution) != shipped:
        rerun = {
            "status": FAILED_CHECK,
            "why": f"{bases[0]} is registered by {registry()[bases[0]].distribution}, not by the bundle's "
            f"wheel ({shipped})",
        }
    else:
        chosen = sample([r["trial"] for r in records], k, sha256, name)
        system, split, protocol = key
        rerun = rerun_condition(
            method=bases[0],
            system=system,
            split=split,
            protocol=protocol,
            records=records,
            saved=saved,
            chosen=chosen,
            **run,
        )
    if rerun["status"] == REPRODUCED and rerun.get("isolation") != SANDBOX:
        # only the harness's sandboxed rerun verifies: a plain worker could read the truth
        rerun = {
            **rerun,
            "status": FAILED_CHECK,
            "why": "reproduced outside the sandbox (bubblewrap does not "
            "run here), which does not verify; verify on a machine where it runs",
        }
    out = {**entry, "status": rerun["status"], "rerun": rerun}
    if private is not None and rerun["status"] != FAILED_CHECK and key[2] == DEFAULT_PROTOCOL:
        out["private"] = private_condition(
            method=bases[0], system=key[0], split=key[1], records=records, datasets=private, **run
        )
    return out


def _conditions(
    by_condition: dict[tuple, list[dict]],
    saved: dict[tuple, dict[int, Any]],
    settings: dict[str, Any],
    *,
    rerun: int | None,
    sha256: str,
) -> dict[str, dict[str, Any]]:
    """Every condition's entry: its rescore, then its rerun."""
    return {
        _condition_name(*key): _with_rerun(
            _verify_condition(load_test_set(*key), items, saved[key]),
            key,
            items,
            saved[key],
            k=rerun,
            sha256=sha256,
            **settings,
        )
        for key, items in sorted(by_condition.items())
    }


def verify(
    bundle: Path,
    *,
    out: Path | None = None,
    rerun: int | None = RERUN_TRIALS,
    private: Path | None = None,
) -> tuple[Path, dict[str, Any]]:
    """Rescore every submitted trial of ``bundle``, rerun ``rerun`` of each condition's trials
    (None: all of them; 0: none), run the method on the private test set in ``private``
    where given (its mean beside the public one), and write the verification report
    (beside the bundle, or in ``out``); returns the report's path and the report."""
    bundle = Path(bundle)
    read = read_bundle(bundle)
    records, problems = valid_records(read.header, read.records)
    if problems:
        raise BenchError(f"{bundle} cannot be verified: {problems[0]}; only a valid bundle is rescored")
    saved: dict[tuple, dict[int, Any]] = defaultdict(dict)
    for item in read.reconstructions:
        line = item[RECONSTRUCTION]
        if isinstance(line, dict) and isinstance(line.get("trial"), int):
            saved[(line.get("system"), line.get("split"), line.get("protocol"))][line["trial"]] = line
    by_condition: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        by_condition[(r["system"], r["split"], r["protocol"])].append(r)
    isolation = isolation_here()
    with installed(read.distribution) if read.distribution else contextlib.nullcontext() as shipped:
        settings = {
            "label": read.header["method"],
            "profile": read.header["profile"],
            "isolation": isolation,
            "shipped": shipped,
            "private": private,
        }
        conditions = _conditions(by_condition, saved, settings, rerun=rerun, sha256=read.sha256)
    installation = (
        {"from": "the bundle's wheel", **{k: read.distribution.get(k) for k in ("filename", "sha256")}}
        if read.distribution
        else {"from": "the method as installed here (the bundle carries no wheel)"}
    )
    report = {
        "report_version": REPORT_VERSION,
        "bundle": bundle.name,
        "bundle_sha256": read.sha256,
        "method": read.header["method"],
        "profile": read.header["profile"],
        "suite_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "tolerance": {"relative": RELATIVE_TOLERANCE, "metrics": list(SCORED_METRICS), "status": "equal"},
        "rerun": {
            "trials_per_condition": "all" if rerun is None else rerun,
            "isolation": isolation,
            "rmse_relative": RMSE_TOLERANCE,
            "states_rms_over_rmse": STATE_TOLERANCE,
            "config_hash": "equal",
        },
        "installed": installation,
        "passed": bool(conditions) and all(c["status"] == REPRODUCED for c in conditions.values()),
        "conditions": conditions,
        "notes": list(NOTES),
    }
    path = report_path(bundle, out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=1, allow_nan=True) + "\n")
    return path, report


def passing_report(path: Path, sha256: str) -> str:
    """The bundle hash a passing verification report at ``path`` names, when it is ``sha256``;
    otherwise a one-line error naming why the report does not admit the bundle."""
    path = Path(path)
    try:
        report = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise BenchError(
            f"{path} is not a verification report ({exc}); run 'pidm-bench verify BUNDLE'"
        ) from None
    if not isinstance(report, dict) or report.get("bundle_sha256") != sha256:
        named = report.get("bundle_sha256") if isinstance(report, dict) else None
        raise BenchError(
            f"{path} is the report of another bundle (sha256 {named}, this one's is {sha256}); "
            "run 'pidm-bench verify' on this bundle"
        )
    conditions = report.get("conditions")
    if report.get("passed") is not True or not isinstance(conditions, dict) or not conditions:
        raise BenchError(f"{path} is not a passing verification report; the bundle is not verified")
    for name, entry in conditions.items():
        status = entry.get("status") if isinstance(entry, dict) else None
        if status != REPRODUCED:
            raise BenchError(f"{path}: {name} {status}, not {REPRODUCED}; the bundle is not verified")
    return sha256

"""The schema of a trial record (one JSON line of the results store), versioned, and the one
constructor of a record (``trial_record``).

Version 2 adds ``schema_version``, ``attempt`` (the n-th try of a trial) and ``isolation``
(how the method ran: ``process``, ``sandbox`` or ``in-process``). Records written before
those fields existed read as version 1 with ``attempt`` 1 and isolation ``in-process``
(the runner of that time ran methods in its own process). ``docs/records.md`` describes
every field; ``TrialRecord.model_json_schema()`` is the machine-readable form.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from pidm_bench.core.kinds import FAILED, IN_PROCESS, OK, Isolation, Status

SCHEMA_VERSION = 2
# what every scored trial carries; a record of an ok or diverged trial without them
# cannot enter a mean
SCORED_METRICS = ("rmse", "rmse_paper")
# how a merged submission's records were checked (``provenance.verification``); the
# suite's own runs carry no mark
# the probabilistic scores (``science.probabilistic``): written since issue 28, absent from
# older records, which still load; a point estimate (``crps_kind`` point) has None for those
# that need samples
CRPS_KINDS = ("ensemble", "point")
SAMPLE_METRICS = (
    "spread_skill",
    "ensemble_spread",
    "ensemble_mean_rmse",
    "coverage_50",
    "coverage_90",
    "rank_histogram",
)
SELF_REPORTED = "self-reported"
VERIFIED = "verified"
Verification = Literal["self-reported", "verified"]


class Provenance(BaseModel):
    """Where the record came from; the store requires only the test file's hash (part of
    the trial's key), the rest is recorded as the runner found it."""

    model_config = ConfigDict(extra="allow")

    dataset_sha256: str
    suite_version: str | None = None
    git_commit: str | None = None
    # set by ``pidm-bench merge`` on every record of a submitted bundle
    verification: Verification | None = None
    bundle_sha256: str | None = Field(None, pattern=r"^[0-9a-f]{64}$")


class TrialRecord(BaseModel):
    """One trial of one method configuration on one system, split and protocol."""

    model_config = ConfigDict(extra="allow")

    schema_version: int = Field(1, ge=1, le=SCHEMA_VERSION)
    method: str = Field(min_length=1)
    base_method: str | None = None
    profile: str
    config_hash: str = Field(min_length=1)
    oracle: bool = False
    capabilities: list[str] = Field(default_factory=list)
    system: str
    split: str
    protocol: str
    trial: int = Field(ge=0)
    attempt: int = Field(1, ge=1)
    isolation: Isolation = IN_PROCESS
    regime: str | None = None
    status: Status
    error: str | None = None
    metrics: dict[str, Any]
    diagnostics: dict[str, Any] = Field(default_factory=dict)
    timing: dict[str, Any] = Field(default_factory=dict)
    provenance: Provenance
    finished_at: str | None = None

    @model_validator(mode="after")
    def _scored_trials_have_scores(self) -> TrialRecord:
        if self.status != FAILED:
            for key in SCORED_METRICS:
                value = self.metrics.get(key)
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"a {self.status} trial needs a number for metrics.{key}, got {value!r}")
            if self.status == OK and not math.isfinite(float(self.metrics["rmse_paper"])):
                raise ValueError("an ok trial has a non-finite metrics.rmse_paper")
        if "crps_kind" in self.metrics:
            _check_probabilistic(self.metrics)
        return self


def _check_probabilistic(metrics: dict[str, Any]) -> None:
    """Raise a ValueError naming the field unless the probabilistic scores fit their kind:
    a number for ``crps``; for an ensemble a rank histogram of ``crps_members`` + 1 counts
    (none where its samples were not finite and ``crps`` is NaN), for a point estimate None
    for every score that needs samples."""
    kind = metrics["crps_kind"]
    if kind not in CRPS_KINDS:
        raise ValueError(f"metrics.crps_kind is {kind!r}, expected one of {', '.join(CRPS_KINDS)}")
    crps = metrics.get("crps")
    if isinstance(crps, bool) or not isinstance(crps, (int, float)):
        raise ValueError(f"metrics.crps needs a number, got {crps!r}")
    if kind == "point":
        given = [key for key in SAMPLE_METRICS if metrics.get(key) is not None]
        if given:
            raise ValueError(f"metrics.{given[0]} is set on a point estimate (crps_kind point)")
        return
    members, ranks = metrics.get("crps_members"), metrics.get("rank_histogram")
    if isinstance(members, bool) or not isinstance(members, int) or members < 1:
        raise ValueError(f"metrics.crps_members needs a positive integer, got {members!r}")
    if ranks is None and not math.isfinite(float(crps)):  # a diverged trial's samples
        return
    if (
        not isinstance(ranks, list)
        or len(ranks) != members + 1
        or not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in ranks)
    ):
        raise ValueError(f"metrics.rank_histogram needs {members + 1} counts (crps_members + 1)")


def record_problem(data: Any) -> str | None:
    """The first problem of ``data`` as a record, on one line and naming the field
    (``metrics.rmse: ...``); None for a valid record."""
    if not isinstance(data, dict):
        return f"not a JSON object ({type(data).__name__})"
    try:
        TrialRecord.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "record"
        return " ".join(f"{where}: {first['msg']}".split())
    return None


def validate_record(data: Any) -> tuple[dict[str, Any] | None, str | None]:
    """``(record, None)`` for a valid record (defaults of version 1 filled in), or
    ``(None, reason)``: the first problem, on one line."""
    reason = record_problem(data)
    if reason is not None:
        return None, reason
    filled = dict(data)
    filled.setdefault("schema_version", 1)
    filled.setdefault("attempt", 1)
    filled.setdefault("isolation", IN_PROCESS)
    return filled, None


def trial_record(
    *,
    method: str,
    base_method: str,
    profile: str,
    config_hash: str,
    oracle: bool,
    capabilities: list[str],
    isolation: Isolation,
    provenance: dict[str, Any],
    system: str,
    split: str,
    protocol: str,
    trial: int,
    attempt: int,
    regime: str | None,
    status: Status,
    error: str | None,
    metrics: dict[str, Any],
    diagnostics: dict[str, Any],
    timing: dict[str, Any],
    finished_at: str,
) -> dict[str, Any]:
    """The record of one trial attempt at the current schema version, as the results store
    writes it (``ResultsFile.append`` validates it against ``TrialRecord``). The fields and
    their order are those of every record written since version 2."""
    return {
        "schema_version": SCHEMA_VERSION,
        "method": method,
        "base_method": base_method,
        "profile": profile,
        "config_hash": config_hash,
        "oracle": oracle,
        "capabilities": capabilities,
        "isolation": isolation,
        "provenance": provenance,
        "system": system,
        "split": split,
        "protocol": protocol,
        "trial": trial,
        "attempt": attempt,
        "regime": regime,
        "status": status,
        "error": error,
        "metrics": metrics,
        "diagnostics": diagnostics,
        "timing": timing,
        "finished_at": finished_at,
    }

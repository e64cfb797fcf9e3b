"""The results store: one JSON record per trial attempt, appended (and flushed to disk) the
moment it finishes, one file per method, profile, system and split.

It is safe under crashes and concurrent runs: every file has a lock (``<file>.lock``) that
a run holds while it decides what is pending and appends; a torn last line (a kill or power
loss mid-write) is moved to ``<file>.torn`` before the next append, so it never swallows
the record written after it. Every record is validated against the record schema
(``pidm_bench.store.record_schema``) when it is written, where a malformed one is refused
with an ``InvalidRecordError`` and nothing is written, and again on read (for records of
older code, or damaged on disk), where a bad line is named by file and line, left out and
counted, never a crash; records read twice (the same trial and attempt) are counted once,
with a warning.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from filelock import FileLock

from pidm_bench.core.arrays import json_default
from pidm_bench.core.errors import BenchError
from pidm_bench.core.kinds import FAILED
from pidm_bench.data.protocols import DEFAULT_PROTOCOL
from pidm_bench.science.metrics import PAPER_NAN_SCORE
from pidm_bench.store.record_schema import record_problem, validate_record

SCORE = "m.rmse_paper"  # the paper's rule: NaN -> 999, clipped to 1e6

DEFAULT_RESULTS = Path("results")


class InvalidRecordError(BenchError, ValueError):
    """A record refused by the store on write (it does not match the record schema)."""


class StaleResultWarning(UserWarning):
    """Records left out because they were made on test data other than the frozen files."""


class InvalidRecordWarning(UserWarning):
    """Lines of a results file that are not valid records (named by file and line)."""


class DuplicateRecordWarning(UserWarning):
    """The same trial attempt recorded more than once (counted once)."""


class TornLineWarning(UserWarning):
    """A results file whose last line was cut by a crash, repaired before appending."""


def trial_key(record: dict[str, Any]) -> tuple:
    """What identifies a trial's result: a rerun with the same key skips it. The test
    file's sha256 is part of it, so a record made on other test data is never counted as
    done."""
    return (
        record["method"],
        record["config_hash"],
        (record.get("provenance") or {}).get("dataset_sha256", ""),
        record["system"],
        record["split"],
        record["protocol"],
        record["trial"],
    )


def results_file(
    results_dir: Path, profile: str, method: str, system: str, split: str, protocol: str = DEFAULT_PROTOCOL
) -> Path:
    """The records of one condition: ``<system>-<split>.jsonl`` under the paper's protocol,
    ``<system>-<split>@<protocol>.jsonl`` under another (a sweep's)."""
    suffix = "" if protocol == DEFAULT_PROTOCOL else f"@{protocol}"
    return Path(results_dir) / profile / method / f"{system}-{split}{suffix}.jsonl"


@dataclass
class Scan:
    """What one read of a results file found: valid records (in file order) and one line
    per problem (``file:line: reason``)."""

    records: list[dict[str, Any]]
    problems: list[str]


class ResultsFile:
    """One results file and its lock. The lock is re-entrant within a process, so a run
    can hold it across a condition while each append takes it again."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.lock = FileLock(str(self.path) + ".lock")

    def scan(self) -> Scan:
        return scan_file(self.path)

    def append(self, record: dict[str, Any]) -> None:
        """Append ``record`` (flushed to disk) under the lock. The line is checked first, as a
        later read will parse it: a record that is not valid raises an InvalidRecordError
        naming the field, and the file is left as it was."""
        line = json.dumps(record, default=json_default, allow_nan=True) + "\n"
        reason = record_problem(json.loads(line))
        if reason is not None:
            raise InvalidRecordError(f"{self.path}: refused to write an invalid record: {reason}")
        with self.lock:
            self._repair_torn_tail()
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())

    def _repair_torn_tail(self) -> None:
        """Move a last line without its newline (a write cut by a crash) to ``.torn``."""
        if not self.path.is_file() or self.path.stat().st_size == 0:
            return
        with open(self.path, "rb+") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) == b"\n":
                return
            f.seek(0)
            data = f.read()
            cut = data.rfind(b"\n") + 1
            with open(str(self.path) + ".torn", "ab") as torn:
                torn.write(data[cut:] + b"\n")
            f.truncate(cut)
            f.flush()
            os.fsync(f.fileno())
        warnings.warn(
            f"{self.path}: the last line was cut by a crash ({len(data) - cut} bytes); moved to "
            f"{self.path.name}.torn before appending (that trial reruns)",
            TornLineWarning,
            stacklevel=3,
        )


def scan_file(path: Path) -> Scan:
    """Every valid record of ``path`` and every bad line, named by file and line."""
    path = Path(path)
    records: list[dict[str, Any]] = []
    problems: list[str] = []
    if not path.is_file():
        return Scan(records, problems)
    with open(path, "rb") as f:
        data = f.read()
    lines = data.split(b"\n")
    torn_tail = not data.endswith(b"\n") and lines[-1] != b""
    for number, raw in enumerate(lines, start=1):
        if not raw.strip():
            continue
        try:
            parsed = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            last = number == len(lines) and torn_tail
            torn = "torn last line (a write cut by a crash; the trial reruns)"
            reason = torn if last else f"not JSON ({exc})"
            problems.append(f"{path}:{number}: {reason}")
            continue
        record, reason = validate_record(parsed)
        if record is None:
            problems.append(f"{path}:{number}: {reason}")
        else:
            records.append(record)
    return Scan(records, problems)


def read_records(path: Path) -> Iterator[dict[str, Any]]:
    """The valid records of one file (bad lines left out; ``scan_file`` names them)."""
    yield from scan_file(path).records


class Records(list):
    """Records read from a results folder, with what was left out: ``invalid`` (one
    ``file:line: reason`` each), ``duplicates`` (repeated trial attempts, counted once) and
    ``stale`` (made on test files other than the frozen ones)."""

    def __init__(self, records: list[dict], invalid: list[str], duplicates: int, stale: int) -> None:
        super().__init__(records)
        self.invalid, self.duplicates, self.stale = invalid, duplicates, stale

    def of_systems(self, systems: tuple[str, ...] | list[str]) -> Records:
        """The records of ``systems`` only (one suite's), with the same notes of what was
        left out."""
        return Records([r for r in self if r["system"] in systems], self.invalid, self.duplicates, self.stale)

    def notes(self) -> list[str]:
        """One line per kind of record left out, for the rendered pages."""
        out = []
        if self.invalid:
            shown = "; ".join(self.invalid[:3]) + (" ..." if len(self.invalid) > 3 else "")
            out.append(f"{len(self.invalid)} invalid record lines left out ({shown}).")
        if self.duplicates:
            out.append(f"{self.duplicates} duplicated records counted once.")
        if self.stale:
            out.append(f"{self.stale} records made on other test files than the frozen ones left out.")
        return out


def warn_invalid(problems: list[str], where: Path) -> None:
    """One InvalidRecordWarning for the bad lines found under ``where`` (none: no warning)."""
    if problems:
        warnings.warn(
            f"{len(problems)} lines under {where} are not valid records and are left out: {problems[0]}"
            + (" ..." if len(problems) > 1 else ""),
            InvalidRecordWarning,
            stacklevel=3,
        )


def dedupe(records: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], int]:
    """Records with each (trial key, attempt) once, the first kept; and how many were dropped."""
    seen: set[tuple] = set()
    kept = []
    for r in records:
        key = (*trial_key(r), r.get("attempt", 1))
        if key not in seen:
            seen.add(key)
            kept.append(r)
    return kept, len(records) - len(kept)


def load_records(
    results_dir: Path = DEFAULT_RESULTS,
    profile: str | None = None,
    protocol: str | None = DEFAULT_PROTOCOL,
    *,
    datasets: Path | None = None,
) -> Records:
    """Every valid record under ``results_dir`` (one profile, or all) of ``protocol`` (the
    paper's by default, so a sweep's records never enter the leaderboard; None: every
    protocol) made on the frozen test files. What is left out (invalid lines, duplicates,
    records of the default protocol whose test file's sha256 is not the manifest's) is
    warned about and counted on the returned ``Records``. ``datasets``: the folder whose
    manifest names the test files (default the datasets in use; a private set's, to read its
    records beside the public ones)."""
    root = Path(results_dir)
    pattern = f"{profile}/*/*.jsonl" if profile else "*/*/*.jsonl"
    records: list[dict] = []
    invalid: list[str] = []
    for path in sorted(root.glob(pattern)):
        scan = scan_file(path)
        records += [r for r in scan.records if protocol is None or r["protocol"] == protocol]
        invalid += scan.problems
    warn_invalid(invalid, root)
    records, duplicates = dedupe(records)
    if duplicates:
        warnings.warn(
            f"{duplicates} records under {root} repeat a trial attempt already read and are counted once",
            DuplicateRecordWarning,
            stacklevel=2,
        )
    frozen = _frozen_hashes(datasets)
    current = [r for r in records if _on_frozen_data(r, frozen)]
    stale = len(records) - len(current)
    if stale:
        warnings.warn(
            f"{stale} records under {root} were made on test files that are "
            "not the frozen ones (sha256 differs from the dataset manifest) and are left out; "
            "rerun those methods to replace them",
            StaleResultWarning,
            stacklevel=2,
        )
    return Records(current, invalid, duplicates, stale)


def _frozen_hashes(datasets: Path | None = None) -> dict[tuple[str, str, str], str]:
    """(system, split, protocol) -> sha256 of each frozen test file in the manifest."""
    from pidm_bench.data.manifest import load_manifest

    return {
        (system, split, f["protocol"]): f["sha256"]
        for system, entry in load_manifest(datasets)["systems"].items()
        for split, f in entry["files"].items()
    }


def _on_frozen_data(record: dict[str, Any], frozen: dict[tuple[str, str, str], str]) -> bool:
    expected = frozen.get((record.get("system"), record.get("split"), record.get("protocol")))
    used = (record.get("provenance") or {}).get("dataset_sha256")
    return expected is None or used is None or used == expected


def tree_clean(record: dict[str, Any]) -> bool | None:
    """Whether the record was made from a committed tree (records before the field existed:
    read from the ``-dirty`` suffix of their commit); None where the commit is unknown."""
    provenance = record.get("provenance") or {}
    if provenance.get("tree_clean") is not None:
        return bool(provenance["tree_clean"])
    commit = str(provenance.get("git_commit") or "unknown")
    return None if commit == "unknown" else not commit.endswith("-dirty")


def records_frame(records: list[dict]) -> pd.DataFrame:
    """Flatten records into one row per trial attempt (metrics as columns) for aggregation."""
    rows = []
    for r in records:
        row = {
            k: r.get(k)
            for k in (
                "method",
                "system",
                "split",
                "trial",
                "attempt",
                "protocol",
                "profile",
                "status",
                "error",
                "regime",
                "oracle",
                "config_hash",
                "isolation",
            )
        }
        row.update({f"m.{k}": v for k, v in (r.get("metrics") or {}).items() if not isinstance(v, dict)})
        for group in ("mape", "mape_midpoint", "param_estimates"):
            for k, v in ((r.get("metrics") or {}).get(group) or {}).items():
                row[f"m.{group}.{k}"] = v
        row.update({f"t.{k}": v for k, v in (r.get("timing") or {}).items()})
        # a method's numeric per-trial counts (guidance skips, member resets ...), as d.<name>
        diagnostics = r.get("diagnostics") or {}
        row.update(
            {
                f"d.{k}": v
                for k, v in diagnostics.items()
                if isinstance(v, int | float) and not isinstance(v, bool)
            }
        )
        row["tree_clean"] = tree_clean(r)
        if (r.get("provenance") or {}).get("verification"):  # a merged submission's (column only then)
            row["verification"] = r["provenance"]["verification"]
        rows.append(row)
    return pd.DataFrame(rows)


def latest(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per method, condition and trial: the most recent record (the last attempt
    of the latest configuration). A trial whose last attempt failed is scored as the
    paper scores a non-finite result (999): a failure counts against its method in every
    mean, rank and paired test, never leaves the sample."""
    if frame.empty:
        return frame
    frame = frame.drop_duplicates(["method", "system", "split", "protocol", "trial"], keep="last").copy()
    if SCORE not in frame:
        frame[SCORE] = np.nan
    frame.loc[frame["status"] == FAILED, SCORE] = PAPER_NAN_SCORE
    return frame

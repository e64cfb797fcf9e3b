"""Submitting results: ``pidm-bench bundle`` packs one method's records, with their
provenance, into one file; ``pidm-bench merge`` validates a bundle and adds it to a
leaderboard's results.

A bundle is gzipped JSON lines: a header (bundle version, method, profile, suite version,
the sha256 of the frozen test files it was scored on, when it was made), then every record.
Merging refuses, with one line per problem, a bundle whose records do not validate against
the record schema, were scored on other test files than this suite's frozen ones, do not
cover every trial of every condition (5 systems x 2 splits x 30 trials, each with a final
attempt), mix configurations within a condition, or would replace another source's method
of the same name. Records already in the target are not written twice.
"""

from __future__ import annotations

import gzip
import json
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from pidm_bench import __version__
from pidm_bench.core.arrays import json_default
from pidm_bench.core.errors import BenchError
from pidm_bench.data.manifest import load_manifest
from pidm_bench.data.protocols import DEFAULT_PROTOCOL
from pidm_bench.data.splits import SPLITS, TEST_SPLITS
from pidm_bench.store.record_schema import validate_record
from pidm_bench.store.results import ResultsFile, dedupe, load_records, results_file, scan_file, trial_key
from pidm_bench.systems import SYSTEM_NAMES

BUNDLE_VERSION = 1


def _frozen() -> dict[str, str]:
    return {
        f"{system}-{split}": f["sha256"]
        for system, entry in load_manifest()["systems"].items()
        for split, f in entry["files"].items()
    }


def bundle(results_dir: Path, profile: str, method: str, out: Path) -> tuple[Path, int]:
    """Write ``method``'s records under ``results_dir/profile`` to the bundle ``out``;
    returns the path and the number of records."""
    folder = Path(results_dir) / profile / method
    records: list[dict[str, Any]] = []
    for path in sorted(folder.glob("*.jsonl")):
        scan = scan_file(path)
        if scan.problems:
            raise BenchError(f"{scan.problems[0]}; fix or remove that line before bundling")
        records += scan.records
    if not records:
        raise BenchError(
            f"no records of {method} under {folder}; run 'pidm-bench run --method {method}' first"
        )
    header = {
        "bundle_version": BUNDLE_VERSION,
        "method": method,
        "profile": profile,
        "suite_version": __version__,
        "frozen_sha256": _frozen(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "records": len(records),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(out, "wt", encoding="utf-8") as f:
        for item in (header, *records):
            f.write(json.dumps(item, default=json_default, allow_nan=True) + "\n")
    return out, len(records)


def read_bundle(path: Path) -> tuple[dict[str, Any], list[Any]]:
    """The header and raw records of a bundle (not yet validated)."""
    try:
        with gzip.open(path, "rt", encoding="utf-8") as f:
            lines = [json.loads(line) for line in f if line.strip()]
    except (OSError, EOFError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BenchError(
            f"{path} is not a pidm-bench bundle ({exc}); make one with 'pidm-bench bundle'"
        ) from None
    if not lines or not isinstance(lines[0], dict) or lines[0].get("bundle_version") != BUNDLE_VERSION:
        raise BenchError(f"{path} has no bundle header of version {BUNDLE_VERSION}")
    return lines[0], lines[1:]


def bundle_problems(header: dict[str, Any], raw: list[Any], target: Path) -> tuple[list[dict], list[str]]:
    """The bundle's valid records and every reason to refuse it (one line each)."""
    problems: list[str] = []
    records: list[dict] = []
    for number, item in enumerate(raw, start=2):
        record, reason = validate_record(item)
        if record is None:
            problems.append(f"line {number}: not a valid record ({reason})")
        elif record["method"] != header["method"] or record["profile"] != header["profile"]:
            problems.append(
                f"line {number}: a record of {record['method']}/{record['profile']} in the bundle"
            )
        else:
            records.append(record)
    frozen = _frozen()
    final: dict[tuple, str] = {}
    configs: dict[tuple, set] = defaultdict(set)
    for r in records:
        if r["protocol"] != DEFAULT_PROTOCOL:
            continue
        expected = frozen.get(f"{r['system']}-{r['split']}")
        if r["provenance"]["dataset_sha256"] != expected:
            problems.append(
                f"{r['system']} {r['split']} trial {r['trial']}: scored on a test file whose sha256 is not "
                "this suite's frozen one; rerun it on the frozen files"
            )
            break
        final[(r["system"], r["split"], r["trial"])] = r["status"]
        configs[(r["system"], r["split"])].add(r["config_hash"])
    missing = [
        f"{system} {split} trial {i}"
        for system in SYSTEM_NAMES
        for split in TEST_SPLITS
        for i in range(SPLITS[split].size)
        if (system, split, i) not in final
    ]
    if missing:
        problems.append(
            f"{len(missing)} of the {len(SYSTEM_NAMES) * 60} trials have no record (first: {missing[0]}); "
            "run every system and split with --trials 30"
        )
    for (system, split), hashes in configs.items():
        if len(hashes) > 1:
            problems.append(
                f"{system} {split}: {len(hashes)} configurations in one condition; bundle one run"
            )
    sources = {r["provenance"].get("method_source") for r in records}
    existing = {
        r["provenance"].get("method_source")
        for r in load_records(target, header["profile"])
        if r["method"] == header["method"]
    }
    if existing and existing != sources:
        problems.append(
            f"the target already holds {header['method']} from {sorted(map(str, existing))}, this bundle "
            f"is from {sorted(map(str, sources))}; rename the method"
        )
    return records, problems


def merge(path: Path, target: Path) -> int:
    """Validate the bundle ``path`` and append its records to the results folder ``target``;
    returns the number of records written (those already there are skipped)."""
    header, raw = read_bundle(path)
    records, problems = bundle_problems(header, raw, target)
    if problems:
        raise BenchError(
            f"{path} is refused: {problems[0]}" + (f" (and {len(problems) - 1} more)" if problems[1:] else "")
        )
    written = 0
    by_file: dict[Path, list[dict]] = defaultdict(list)
    for r in records:
        by_file[
            results_file(target, r["profile"], r["method"], r["system"], r["split"], r["protocol"])
        ].append(r)
    for file, items in by_file.items():
        rf = ResultsFile(file)
        with rf.lock:
            have = {(*trial_key(r), r.get("attempt", 1)) for r in rf.scan().records}
            for r in dedupe(items)[0]:
                if (*trial_key(r), r.get("attempt", 1)) not in have:
                    rf.append(r)
                    written += 1
    return written

"""Submitting results: ``pidm-bench bundle`` packs one method's records, with their
provenance, into one file; ``pidm-bench merge`` validates a bundle and adds it to a
leaderboard's results.

A bundle is gzipped JSON lines: a header (bundle version, method, profile, suite version,
the sha256 of the frozen test files it was scored on, when it was made), then every record,
then one ``{"reconstruction": ...}`` line per scored trial whose reconstruction the run saved
(``run --save-reconstructions``): what ``pidm-bench verify`` rescores against the truth.
A bundle is never believed. It is read within a budget (``MAX_BUNDLE_BYTES`` compressed and
decompressed, ``MAX_BUNDLE_LINES`` lines, ``MAX_LINE_BYTES`` a line), so a gzip bomb is
refused while it inflates.
Merging refuses, with one line per problem, a bundle whose records do not validate against
the record schema; hold a name that is not a plain file name (path separators, ``..``,
control characters); were scored on other test files than this suite's frozen ones; hold a
negative or infinite score, or a non-finite one in an ok trial; name a system, split or
trial outside the frozen set; hold more records than trials (an attempt twice, or a retry
after a scored attempt); do not cover every trial of every condition (5 systems x 2 splits
x 30 trials); mix configurations within a condition; or name a method that belongs to
another source: a built-in (whose records are the suite's own runs), a plugin registered
here by another distribution, or a method the target already holds from anything but this
same bundle. Every merged record is marked in its provenance with the bundle's sha256 and
how it was verified (``verified``: a passing report of ``pidm-bench verify`` for this
bundle's sha256; ``self-reported`` otherwise). Records already in the target are not written
twice.
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import json
import math
import time
import unicodedata
import zlib
from collections import defaultdict
from pathlib import Path
from typing import Any, NamedTuple

from pidm_bench import __version__
from pidm_bench.core.arrays import json_default
from pidm_bench.core.errors import BenchError
from pidm_bench.core.interface import PROFILES
from pidm_bench.core.registry import registry
from pidm_bench.data.manifest import load_manifest
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, get_protocol
from pidm_bench.data.splits import SPLITS, TEST_SPLITS
from pidm_bench.data.store import sha256_file
from pidm_bench.store.reconstructions import read_reconstructions, reconstructions_dir
from pidm_bench.store.record_schema import SELF_REPORTED, VERIFIED, Verification, validate_record
from pidm_bench.store.results import ResultsFile, dedupe, results_file, scan_file, trial_key
from pidm_bench.systems import SYSTEM_NAMES

BUNDLE_VERSION = 1
# a genuine bundle of 300 records is about 0.5 MB decompressed and a record about 2 kB; with
# its 300 reconstructions about 42 MB, the longest line (lorenz96's) about 0.4 MB
MAX_BUNDLE_BYTES = 64 << 20
MAX_LINE_BYTES = 1 << 20
MAX_BUNDLE_LINES = 100_000
# the record fields that name a folder or file of the results store, or a page's label
NAME_FIELDS = ("method", "base_method", "profile", "protocol", "system", "split")
# metrics that are properties of the dynamics, not errors: they may be negative
SIGNED_METRICS = ("mle_truth", "mle_reconstruction", "param_estimates")
# the key of a bundle line that holds one trial's saved reconstruction, not a record
RECONSTRUCTION = "reconstruction"
DISTRIBUTION = "distribution"
# a wheel rides in one bundle line: its base64 (4/3 of it) stays under MAX_LINE_BYTES
MAX_DISTRIBUTION_BYTES = 700_000


class Bundle(NamedTuple):
    """A bundle as read: its header, raw records and reconstruction lines (neither validated
    yet), the sha256 of the file, and the method's distribution line where it carries one."""

    header: dict[str, Any]
    records: list[Any]
    reconstructions: list[Any]
    sha256: str
    distribution: dict[str, Any] | None = None


def distribution_line(path: Path) -> dict[str, Any]:
    """The bundle line carrying the wheel at ``path`` (its file name, sha256 and bytes in
    base64), or a one-line error: only a wheel, whose installation runs none of its code, and
    one small enough for a bundle line."""
    path = Path(path)
    if path.suffix != ".whl" or not path.is_file():
        raise BenchError(
            f"--distribution {path} is not a wheel file; build one with 'pip wheel --no-deps PLUGIN_FOLDER' "
            "(an sdist would run its setup code when installed)"
        )
    data = path.read_bytes()
    if len(data) > MAX_DISTRIBUTION_BYTES:
        raise BenchError(
            f"--distribution {path} is {len(data)} bytes, above the cap of {MAX_DISTRIBUTION_BYTES}; ship "
            "large model files with the method's fit, not inside its wheel"
        )
    return {
        DISTRIBUTION: {
            "filename": path.name,
            "sha256": hashlib.sha256(data).hexdigest(),
            "base64": base64.b64encode(data).decode("ascii"),
        }
    }


def _frozen() -> dict[str, str]:
    return {
        f"{system}-{split}": f["sha256"]
        for system, entry in load_manifest()["systems"].items()
        for split, f in entry["files"].items()
    }


def saved_reconstructions(path: Path, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The reconstruction lines of the scored trials of the condition file ``path``: the
    states (steps x channels, in the system's channel order) and parameter estimates a run
    with ``--save-reconstructions`` saved beside it."""
    frame = read_reconstructions(reconstructions_dir(path))
    if frame.empty:
        return []
    scored = {r["trial"]: r for r in records if r["status"] != "failed"}
    out = []
    for trial, rows in frame.groupby("trial", sort=True):
        if int(trial) not in scored:
            continue
        record = scored[int(trial)]
        rows = rows.sort_values("step")
        params = [c for c in rows.columns if c.startswith("param_")]
        states = [c for c in rows.columns if c not in ("trial", "step", "t") and c not in params]
        out.append(
            {
                RECONSTRUCTION: {
                    **{k: record[k] for k in ("system", "split", "protocol", "trial")},
                    "channels": states,
                    "states": rows[states].to_numpy(dtype=float).tolist(),
                    "params": rows[params].iloc[0].to_numpy(dtype=float).tolist() if params else None,
                }
            }
        )
    return out


def bundle(
    results_dir: Path, profile: str, method: str, out: Path, distribution: Path | None = None
) -> tuple[Path, int, int]:
    """Write ``method``'s records under ``results_dir/profile``, the reconstructions saved
    beside them and the wheel ``distribution`` of its package (what ``verify`` installs to
    rerun it) to the bundle ``out``; returns the path and the numbers of records and of
    reconstructions."""
    shipped = [] if distribution is None else [distribution_line(distribution)]
    folder = Path(results_dir) / profile / method
    records: list[dict[str, Any]] = []
    reconstructions: list[dict[str, Any]] = []
    for path in sorted(folder.glob("*.jsonl")):
        scan = scan_file(path)
        if scan.problems:
            raise BenchError(f"{scan.problems[0]}; fix or remove that line before bundling")
        records += scan.records
        reconstructions += saved_reconstructions(path, scan.records)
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
        "reconstructions": len(reconstructions),
        "distribution": {k: v for k, v in shipped[0][DISTRIBUTION].items() if k != "base64"}
        if shipped
        else None,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(out, "wt", encoding="utf-8") as f:
        for item in (header, *records, *reconstructions, *shipped):
            f.write(json.dumps(item, default=json_default, allow_nan=True) + "\n")
    return out, len(records), len(reconstructions)


def _bundle_lines(path: Path) -> list[Any]:
    """The JSON lines of a bundle, decompressed a block at a time within the budget of bytes,
    lines and bytes per line, so a gzip bomb is refused as it inflates, never inflated whole."""
    size = path.stat().st_size
    if size > MAX_BUNDLE_BYTES:
        raise BenchError(
            f"{path} is refused: {size} bytes, above the cap of {MAX_BUNDLE_BYTES}; bundle one method"
        )
    lines: list[Any] = []
    total = count = 0
    rest = b""
    with gzip.open(path, "rb") as f:
        while block := f.read(1 << 20):
            total += len(block)
            count += block.count(b"\n")
            if total > MAX_BUNDLE_BYTES:
                raise BenchError(f"{path} is refused: it decompresses to more than {MAX_BUNDLE_BYTES} bytes")
            if count > MAX_BUNDLE_LINES:
                raise BenchError(f"{path} is refused: it holds more than {MAX_BUNDLE_LINES} lines")
            *complete, rest = (rest + block).split(b"\n")
            for number, line in enumerate((*complete, rest), start=count - len(complete) + 1):
                if len(line) > MAX_LINE_BYTES:
                    raise BenchError(
                        f"{path} is refused: line {number} is longer than {MAX_LINE_BYTES} bytes"
                    )
            lines += [json.loads(line) for line in complete if line.strip()]
    if rest.strip():
        lines.append(json.loads(rest))
    return lines


def read_bundle(path: Path) -> Bundle:
    """The header, raw records and reconstructions (not yet validated) and sha256 of a bundle."""
    path = Path(path)
    try:
        lines = _bundle_lines(path)
    except (OSError, EOFError, zlib.error, json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise BenchError(
            f"{path} is not a pidm-bench bundle ({exc}); make one with 'pidm-bench bundle'"
        ) from None
    if not lines or not isinstance(lines[0], dict) or lines[0].get("bundle_version") != BUNDLE_VERSION:
        raise BenchError(f"{path} has no bundle header of version {BUNDLE_VERSION}")
    body = lines[1:]

    def of(kind: str) -> list[Any]:
        return [item for item in body if isinstance(item, dict) and set(item) == {kind}]

    saved, shipped = of(RECONSTRUCTION), of(DISTRIBUTION)
    records = [
        item
        for item in body
        if not (isinstance(item, dict) and set(item) in ({RECONSTRUCTION}, {DISTRIBUTION}))
    ]
    if len(shipped) > 1:
        raise BenchError(f"{path} carries {len(shipped)} distributions; a bundle carries one method's wheel")
    return Bundle(lines[0], records, saved, sha256_file(path), shipped[0][DISTRIBUTION] if shipped else None)


def name_problem(value: Any) -> str | None:
    """Why ``value`` cannot be a name that becomes a folder, a file or a label (None if it can)."""
    if not isinstance(value, str) or not value.strip():
        return f"{value!r} is not a name"
    if "/" in value or "\\" in value or ".." in value or value.startswith("."):
        return f"{value!r} holds a path separator or '..'"
    if any(unicodedata.category(c).startswith("C") for c in value):
        return f"{value!r} holds a control character"
    return None


def _header_problems(header: dict[str, Any]) -> list[str]:
    problems = [
        f"header {field}: {why}"
        for field in ("method", "profile")
        if (why := name_problem(header.get(field)))
    ]
    if not problems and header["profile"] not in PROFILES:
        problems.append(f"header profile {header['profile']!r} is not one of {', '.join(PROFILES)}")
    return problems


def _condition_problem(record: dict[str, Any]) -> str | None:
    """A valid record's first unsafe name, or its condition or trial outside the frozen set."""
    for field in NAME_FIELDS:
        if record.get(field) is not None and (why := name_problem(record[field])):
            return f"{field}: {why}"
    if record["system"] not in SYSTEM_NAMES or record["split"] not in TEST_SPLITS:
        return f"{record['system']} {record['split']} is not a test condition of this suite"
    try:
        get_protocol(record["protocol"])
    except BenchError as exc:
        return str(exc)
    size = SPLITS[record["split"]].size
    if record["trial"] >= size:
        return f"trial {record['trial']} is outside the frozen {record['split']} trials 0-{size - 1}"
    return None


def _numbers(metrics: dict[str, Any], prefix: str = "") -> list[tuple[str, float]]:
    out = []
    for key, value in metrics.items():
        if isinstance(value, dict):
            out += _numbers(value, f"{prefix}{key}.")
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out.append((prefix + key, float(value)))
    return out


def score_problem(record: dict[str, Any]) -> str | None:
    """The first score of ``record`` that no trial can have: an infinite or negative error, a
    non-finite score of an ok trial, or a non-finite ``rmse_paper`` (what ranks a method)."""
    for key, value in _numbers(record["metrics"]):
        signed = key.split(".")[0] in SIGNED_METRICS
        if math.isinf(value) or (math.isnan(value) and (record["status"] == "ok" or key == "rmse_paper")):
            return f"metrics.{key} = {value} is not finite"
        if value < 0 and not signed:
            return f"metrics.{key} = {value} is negative"
    return None


def _attempt_problems(records: list[dict]) -> list[str]:
    """More records than trials: an attempt recorded twice, or a retry after a scored attempt
    (a trial is retried only after it failed)."""
    attempts: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        attempts[(r["config_hash"], r["system"], r["split"], r["protocol"], r["trial"])].append(r)
    for (_, system, split, protocol, trial), tries in attempts.items():
        numbers = sorted(r["attempt"] for r in tries)
        where = f"{system} {split} {protocol} trial {trial}"
        if numbers != list(range(1, len(numbers) + 1)):
            return [f"{where}: attempts {numbers}, not 1 to {len(numbers)} once each; bundle one run"]
        if any(r["status"] != "failed" for r in tries if r["attempt"] < len(numbers)):
            return [f"{where}: {len(numbers)} attempts, a retry after a scored attempt; bundle one run"]
    return []


def _owner_problems(method: str, sources: set[Any], target: Path, profile: str, sha256: str) -> list[str]:
    """Why ``method`` belongs to another source than this bundle: a built-in, a plugin
    registered here by another distribution, or records in the target from anything but
    this bundle."""
    entry = registry().get(method)
    if entry is not None and entry.target.startswith("pidm_bench."):
        return [f"{method} is a built-in method, whose records are the suite's own runs; rename the method"]
    if entry is not None and sources != {entry.distribution}:
        return [
            f"{method} is registered here by {entry.distribution}, this bundle is from "
            f"{sorted(map(str, sources))}; rename the method"
        ]
    held = {
        str((r["provenance"].get("bundle_sha256")) or "a run of this suite")
        for path in sorted((Path(target) / profile / method).glob("*.jsonl"))
        for r in scan_file(path).records
    }
    if held - {sha256}:
        return [
            f"the target already holds {method} from {', '.join(sorted(held - {sha256}))}; rename the "
            f"method, or remove {Path(target) / profile / method} to replace it"
        ]
    return []


def valid_records(header: dict[str, Any], raw: list[Any]) -> tuple[list[dict], list[str]]:
    """The bundle's records, each valid, of its method and profile, safely named and inside
    the frozen set, or (none and) every reason one is not (one line each)."""
    problems = _header_problems(header)
    if problems:
        return [], problems
    records: list[dict] = []
    for number, item in enumerate(raw, start=2):
        record, reason = validate_record(item)
        if record is None:
            problems.append(f"line {number}: not a valid record ({reason})")
        elif record["method"] != header["method"] or record["profile"] != header["profile"]:
            problems.append(
                f"line {number}: a record of {record['method']!r}/{record['profile']!r} in a bundle of "
                f"{header['method']}/{header['profile']}"
            )
        elif reason := _condition_problem(record) or score_problem(record):
            problems.append(f"line {number}: {reason}")
        else:
            records.append(record)
    return ([], problems) if problems else (records, [])


def bundle_problems(
    header: dict[str, Any], raw: list[Any], target: Path, sha256: str
) -> tuple[list[dict], list[str]]:
    """The bundle's valid records and every reason to refuse it (one line each)."""
    records, problems = valid_records(header, raw)
    if problems:
        return [], problems
    problems += _attempt_problems(records)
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
    problems += _owner_problems(header["method"], sources, target, header["profile"], sha256)
    return records, problems


def merge(
    path: Path,
    target: Path,
    *,
    verification: Verification = SELF_REPORTED,
    verified_sha256: str | None = None,
) -> int:
    """Validate the bundle ``path`` and append its records to the results folder ``target``,
    each marked with the bundle's sha256 and ``verification``; returns the number of records
    written (those already there are skipped). ``verified`` needs ``verified_sha256``, the
    hash a passing verification report names, to be this bundle's (read here, so a bundle
    swapped after its report was checked is refused). Nothing is written unless the whole
    bundle is valid."""
    header, raw, _, sha256, _ = read_bundle(path)
    if verification == VERIFIED and verified_sha256 != sha256:
        raise BenchError(
            f"{path} is refused: its sha256 {sha256} is not the verified bundle's {verified_sha256}; "
            f"run 'pidm-bench verify {path}' again"
        )
    records, problems = bundle_problems(header, raw, target, sha256)
    if problems:
        raise BenchError(
            f"{path} is refused: {problems[0]}" + (f" (and {len(problems) - 1} more)" if problems[1:] else "")
        )
    written = 0
    by_file: dict[Path, list[dict]] = defaultdict(list)
    for r in records:
        r["provenance"] = {**r["provenance"], "bundle_sha256": sha256, "verification": verification}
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

"""The results store: one JSON record per trial, appended (and flushed to disk) the moment
the trial finishes, one file per method, profile, system and split. Reading skips a torn
last line, so a killed run loses at most the trial that was being written."""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pandas as pd

DEFAULT_RESULTS = Path("results")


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


def results_file(results_dir: Path, profile: str, method: str, system: str, split: str) -> Path:
    return Path(results_dir) / profile / method / f"{system}-{split}.jsonl"


def append_record(path: Path, record: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps(record, default=_json_default, allow_nan=True) + "\n"
    with open(path, "a", encoding="utf-8") as f:
        f.write(line)
        f.flush()
        os.fsync(f.fileno())


def _json_default(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    return str(value)


def read_records(path: Path) -> Iterator[dict[str, Any]]:
    if not path.is_file():
        return
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                continue  # a line torn by a kill mid-write; that trial simply reruns


class StaleResultWarning(UserWarning):
    """Records left out because they were made on test data other than the frozen files."""


def load_records(results_dir: Path = DEFAULT_RESULTS, profile: str | None = None) -> list[dict]:
    """Every record under ``results_dir`` (one profile, or all) made on the frozen test
    files; records of the default protocol whose test file's sha256 is not the manifest's
    (a rebuilt or edited file) are left out with a StaleResultWarning."""
    root = Path(results_dir)
    pattern = f"{profile}/*/*.jsonl" if profile else "*/*/*.jsonl"
    records = [r for path in sorted(root.glob(pattern)) for r in read_records(path)]
    frozen = _frozen_hashes()
    current = [r for r in records if _on_frozen_data(r, frozen)]
    if len(current) < len(records):
        warnings.warn(
            f"{len(records) - len(current)} records under {root} were made on test files that are "
            "not the frozen ones (sha256 differs from datasets/manifest.json) and are left out; "
            "rerun those methods to replace them",
            StaleResultWarning,
            stacklevel=2,
        )
    return current


def _frozen_hashes() -> dict[tuple[str, str, str], str]:
    """(system, split, protocol) -> sha256 of each frozen test file in the manifest."""
    from pidm_bench.data.manifest import load_manifest

    return {
        (system, split, f["protocol"]): f["sha256"]
        for system, entry in load_manifest()["systems"].items()
        for split, f in entry["files"].items()
    }


def _on_frozen_data(record: dict[str, Any], frozen: dict[tuple[str, str, str], str]) -> bool:
    expected = frozen.get((record.get("system"), record.get("split"), record.get("protocol")))
    used = (record.get("provenance") or {}).get("dataset_sha256")
    return expected is None or used is None or used == expected


def records_frame(records: list[dict]) -> pd.DataFrame:
    """Flatten records into one row per trial (metrics as columns) for aggregation."""
    rows = []
    for r in records:
        row = {
            k: r.get(k)
            for k in (
                "method",
                "system",
                "split",
                "trial",
                "protocol",
                "profile",
                "status",
                "error",
                "regime",
                "oracle",
                "config_hash",
            )
        }
        row.update({f"m.{k}": v for k, v in (r.get("metrics") or {}).items() if not isinstance(v, dict)})
        for group in ("mape", "mape_midpoint", "param_estimates"):
            for k, v in ((r.get("metrics") or {}).get(group) or {}).items():
                row[f"m.{group}.{k}"] = v
        row.update({f"t.{k}": v for k, v in (r.get("timing") or {}).items()})
        rows.append(row)
    return pd.DataFrame(rows)

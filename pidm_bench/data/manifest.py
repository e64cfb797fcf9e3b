"""The dataset manifest: sha256 of every frozen file, generator settings, normalisation
statistics, per-trajectory hashes of the regenerated training splits, suite version."""

from __future__ import annotations

import json
from pathlib import Path

from pidm_bench.data.paths import datasets_dir
from pidm_bench.errors import DatasetError

MANIFEST_NAME = "manifest.json"


def manifest_path(directory: Path | None = None) -> Path:
    return (directory or datasets_dir()) / MANIFEST_NAME


def load_manifest(directory: Path | None = None) -> dict:
    path = manifest_path(directory)
    if not path.is_file():
        raise DatasetError(f"no dataset manifest at {path}; run 'pidm-bench datasets build'")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(
            f"{path} is not valid JSON ({exc.msg}); restore it with 'git checkout -- {path}'"
        ) from None


def save_manifest(manifest: dict, directory: Path | None = None) -> Path:
    path = manifest_path(directory)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return path


def system_entry(manifest: dict, system: str) -> dict:
    try:
        return manifest["systems"][system]
    except KeyError:
        raise DatasetError(
            f"the manifest has no entry for {system}; run 'pidm-bench datasets build --system {system}'"
        ) from None

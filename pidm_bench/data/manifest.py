"""The dataset manifest: sha256 of every frozen file, generator settings, normalisation
statistics, per-trajectory hashes of the regenerated training splits, suite version.

Every field that changes a score is covered by a hash stored beside it: per system one
sha256 for each of its ``normalisation``, ``files`` and ``splits`` sections, and one for the
``generator`` settings. Loading checks the manifest's structure and those hashes, so a
hand edit (a changed ``state_max``, a removed system, a missing key) is a one-line error
naming the system, the section and the command that restores the file, never a silent
change of every score.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any

from pidm_bench.core.errors import DatasetError
from pidm_bench.data.paths import datasets_dir, restore_hint

MANIFEST_NAME = "manifest.json"
HASHED_SECTIONS = ("normalisation", "files", "splits")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_cache: dict[tuple[str, int, int], dict] = {}


def manifest_path(directory: Path | None = None) -> Path:
    return (directory or datasets_dir()) / MANIFEST_NAME


def section_hash(value: Any) -> str:
    """sha256 of a manifest section's canonical JSON."""
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()


def stamp_hashes(manifest: dict) -> dict:
    """Write the section hashes of every system and of the generator into ``manifest``."""
    for entry in manifest.get("systems", {}).values():
        entry["sha256"] = {k: section_hash(entry[k]) for k in HASHED_SECTIONS if k in entry}
    if "generator" in manifest:
        manifest["generator_sha256"] = section_hash(manifest["generator"])
    return manifest


def _system_problems(name: str, entry: Any, private: bool = False) -> list[str]:
    from pidm_bench.data.splits import SPLITS, TEST_SPLITS, TRAINING_SPLITS
    from pidm_bench.systems import get_system

    if not isinstance(entry, dict):
        return [f"the entry of {name} is not an object"]
    missing = [k for k in (*HASHED_SECTIONS, "sha256") if k not in entry]
    if missing:
        return [f"the entry of {name} lacks {', '.join(missing)}"]
    problems = []
    for section in HASHED_SECTIONS:
        if entry["sha256"].get(section) != section_hash(entry[section]):
            problems.append(f"the {section} of {name} do not match their sha256 (edited by hand?)")
    system = get_system(name)
    norm = entry["normalisation"]
    for key, size in (("state", system.state_dim), ("param", system.param_dim)):
        lo, hi = norm.get(f"{key}_min"), norm.get(f"{key}_max")
        if not (isinstance(lo, list) and isinstance(hi, list) and len(lo) == len(hi) == size):
            problems.append(f"normalisation.{key}_min/{key}_max of {name} must be lists of {size} numbers")
        elif not all(isinstance(v, (int, float)) and math.isfinite(v) for v in lo + hi) or any(
            h <= low for low, h in zip(lo, hi, strict=True)
        ):
            problems.append(f"normalisation.{key}_min/{key}_max of {name} must be finite with max > min")
    for split in TEST_SPLITS:
        f = entry["files"].get(split)
        if not isinstance(f, dict) or not {"path", "protocol", "sha256"} <= set(f):
            problems.append(f"files.{split} of {name} needs path, protocol and sha256")
        elif not _SHA256.match(str(f["sha256"])):
            problems.append(f"files.{split}.sha256 of {name} is not a sha256")
    for split in (*TRAINING_SPLITS, *TEST_SPLITS):
        s = entry["splits"].get(split)
        if not isinstance(s, dict) or not {"seed", "size", "hash"} <= set(s):
            problems.append(f"splits.{split} of {name} needs seed, size and hash")
        # a private test set (``pidm_bench.data.private``) keeps its key-derived seeds out of it
        elif (s["seed"], s["size"]) != (
            None if private and split in TEST_SPLITS else SPLITS[split].seed,
            SPLITS[split].size,
        ):
            got = f"{s['seed']}/{s['size']}"
            problems.append(f"splits.{split} of {name} has seed/size {got}, not the suite's")
        elif split in TRAINING_SPLITS and len(s.get("trajectory_hashes", [])) != s["size"]:
            problems.append(f"splits.{split}.trajectory_hashes of {name} must have {s['size']} entries")
    return problems


def manifest_problems(manifest: Any, systems: tuple[str, ...] | None = None) -> list[str]:
    """Every structural or hash problem of ``manifest`` (one line each), for ``systems``
    (default: every system of the suite)."""
    from pidm_bench.systems import SYSTEM_NAMES

    if not isinstance(manifest, dict) or not isinstance(manifest.get("systems"), dict):
        return ["it has no 'systems' object"]
    problems = []
    if "generator" in manifest and manifest.get("generator_sha256") != section_hash(manifest["generator"]):
        problems.append("the generator settings do not match their sha256 (edited by hand?)")
    for name in systems or SYSTEM_NAMES:
        if name not in manifest["systems"]:
            problems.append(f"it has no entry for {name}")
        else:
            problems += _system_problems(name, manifest["systems"][name], private="private" in manifest)
    return problems


def load_manifest(directory: Path | None = None, check: bool = True) -> dict:
    """The manifest, its structure and hashes checked (unless ``check`` is False, for
    ``datasets build`` updating it). Parsed once per file version."""
    path = manifest_path(directory)
    if not path.is_file():
        raise DatasetError(f"no dataset manifest at {path}; {restore_hint(path)}")
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key in _cache and check:
        return _cache[key]
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path} is not valid JSON ({exc.msg}); {restore_hint(path)}") from None
    if check:
        present = tuple(manifest.get("systems", {})) if isinstance(manifest, dict) else ()
        problems = manifest_problems(manifest, present or None)
        if problems:
            raise DatasetError(f"{path}: {problems[0]}; {restore_hint(path)}")
        _cache.clear()
        _cache[key] = manifest
    return manifest


def manifest_to_update(directory: Path) -> dict:
    """The manifest in ``directory`` as it is, unchecked, for a build that adds to it; an
    empty one where there is none yet (or it does not read)."""
    try:
        return load_manifest(directory, check=False)
    except DatasetError:
        return {"systems": {}}


def save_manifest(manifest: dict, directory: Path | None = None) -> Path:
    path = manifest_path(directory)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(stamp_hashes(manifest), indent=1, sort_keys=True) + "\n")
    return path


def system_entry(manifest: dict, system: str) -> dict:
    try:
        return manifest["systems"][system]
    except KeyError:
        path = manifest_path()
        raise DatasetError(f"the manifest {path} has no entry for {system}; {restore_hint(path)}") from None

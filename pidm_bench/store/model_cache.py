"""The model cache: a trained method's state, keyed by what determines it (its fit identity,
the system, the manifest's training-data hashes and the normalisation it trained under);
a miss falls back to the checkpoint shipped with the package where there is one
(``pidm_bench.store.shipped``), then to fitting.

An entry is a folder ``<cache>/models/<owner>/<fit name>/<system>/<key>/`` holding what the
method's ``save`` wrote and ``fit_info.json``; ``<owner>`` is the distribution the method
comes from, decided by the harness from installed metadata, so a plugin that names another
method's fit identity files its models under its own folder, never under the other's. The
sandbox binds only the worker's own ``models/<owner>`` folder writable.

Trust is the harness's: after a fit it records the sha256 of every file of the entry, and
when it was fitted, in ``<cache>/model-index/`` (outside every worker's writable folder). An
entry loads only when its files match that record; one that does not (written by another
process, from before the index, damaged) is named in a warning, moved aside and fitted
again. Entries are written in a temporary folder and renamed into place, so a killed fit
leaves nothing that looks finished; two processes that fit the same key at once are
serialised by a lock (the second loads what the first trained).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
import uuid
import warnings
from pathlib import Path
from typing import Any

from filelock import FileLock

from pidm_bench.core.interface import Method
from pidm_bench.data.batching import make_training_data
from pidm_bench.data.manifest import load_manifest, system_entry
from pidm_bench.data.paths import cache_dir
from pidm_bench.store import shipped
from pidm_bench.store.provenance import config_hash

INFO_NAME = "fit_info.json"
MODELS = "models"
INDEX = "model-index"


class ModelCacheWarning(UserWarning):
    """A cache entry that could not be loaded and is fitted again."""


def model_identity(method: Method, system: str) -> dict[str, Any]:
    """Everything a fitted model depends on: changing any of it trains a new model."""
    entry = system_entry(load_manifest(), system)
    return {
        "fit": method.fit_identity(),
        "system": system,
        "train_hash": entry["splits"]["train"]["hash"],
        "val_hash": entry["splits"]["val"]["hash"],
        # the normalisation maps every training sample: a model trained under other
        # statistics is another model, even on the same trajectories
        "normalisation": entry["normalisation"],
    }


def fit_name(method: Method) -> str:
    """The name its trained models are filed under (variants that share one network, such as
    PIDM-DP and its ablations, share it)."""
    return str(method.fit_identity().get("method", method.name))


def _plain(name: str, what: str) -> str:
    """``name`` if it is one plain path component, else a one-line error."""
    if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
        raise ValueError(f"{what} {name!r} is not one plain name; fix it (no path separators, no '..')")
    return name


def owner_directory(owner: str) -> Path:
    """The one folder of the model cache that the methods of distribution ``owner`` write."""
    return cache_dir() / MODELS / _plain(owner, "model cache owner")


def model_directory(method: Method, system: str, *, owner: str) -> tuple[Path, str]:
    """The cache folder of ``method`` (from distribution ``owner``) fitted on ``system``, and its key."""
    key = config_hash(model_identity(method, system))
    name = _plain(fit_name(method), f"the fit name of {method.name}")
    return owner_directory(owner) / name / system / key, key


def index_path(directory: Path) -> Path:
    """Where the harness keeps its record of the cache entry ``directory``."""
    relative = directory.resolve().relative_to((cache_dir() / MODELS).resolve())
    return cache_dir() / INDEX / relative.parent / f"{relative.name}.json"


def file_hashes(directory: Path) -> dict[str, str]:
    """The sha256 of every file of ``directory``."""
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(directory.iterdir()) if p.is_file()
    }


def record_entry(directory: Path) -> dict[str, Any]:
    """The harness's record of the entry ``directory`` just fitted or restored: its files'
    hashes and when (written atomically where no worker writes); returns it."""
    record = {"files": file_hashes(directory), "fitted_at": time.time()}
    path = index_path(directory)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f"{path.name}.partial-{uuid.uuid4().hex[:8]}")
    partial.write_text(json.dumps(record, indent=1))
    os.replace(partial, path)
    return record


def recorded_fitted_at(directory: Path) -> float | None:
    """When the harness recorded the entry ``directory``, if every file of it is the one it
    recorded; None otherwise (no record, a changed or added file)."""
    try:
        record = json.loads(index_path(directory).read_text())
        if record["files"] != file_hashes(directory):
            return None
        return float(record["fitted_at"])
    except (OSError, ValueError, TypeError, KeyError):
        return None


def ensure_recorded(directory: Path, *, owner: str, fitted: bool) -> None:
    """The harness's step after a fit reply naming the entry ``directory``: record it when it
    was ``fitted`` anew or is not recorded yet (a restored checkpoint). An entry outside
    ``owner``'s own folder is another method's, which no worker may vouch for: an error."""
    resolved, own = directory.resolve(), owner_directory(owner).resolve()
    if own not in resolved.parents:
        raise ValueError(
            f"the method's worker named the cache entry {directory}, outside its own folder {own}"
        )
    if resolved.is_dir() and (fitted or recorded_fitted_at(resolved) is None):
        record_entry(resolved)


def _move_aside(directory: Path, why: str) -> None:
    aside = directory.with_name(f"{directory.name}.damaged-{uuid.uuid4().hex[:8]}")
    directory.rename(aside)
    warnings.warn(
        f"model cache entry {directory} {why}; moved to {aside.name} and fitting again",
        ModelCacheWarning,
        stacklevel=4,
    )


def _load_entry(method: Method, directory: Path) -> dict[str, Any] | None:
    """The fit record of a complete entry, with the method restored from it; None (after a
    warning naming the file) when the entry is damaged."""
    info_path = directory / INFO_NAME
    try:
        info = json.loads(info_path.read_text())
        if not isinstance(info, dict):
            raise ValueError("not a JSON object")
        method.load(directory)
    except Exception as exc:  # any damage (truncated JSON, unreadable weights) means refit
        _move_aside(directory, f"does not load ({type(exc).__name__}: {exc})")
        return None
    info["cached"] = True
    return info


def fit_or_load(
    method: Method,
    system: str,
    device: str = "cpu",
    progress: bool = True,
    refit_before: float | None = None,
    *,
    owner: str,
) -> dict[str, Any]:
    """Restore ``method`` from the model cache, else from the checkpoint shipped with the
    package (``pidm_bench.store.shipped``), else fit it. ``refit_before`` (epoch seconds: a run's
    start, for ``--retrain``) fits anew unless the cached entry was fitted at or after it,
    never from a shipped checkpoint, and replaces the entry: a network that several
    variants share is then trained once per run, not once per variant. Returns the fit
    record (timing, data hashes, ``cached``, ``model_dir``). An entry loads only when its
    files are the ones the harness recorded (``recorded_fitted_at``); the caller records
    what this fitted or restored (``ensure_recorded``)."""
    if not method.capabilities.trainable:
        return {"fit_seconds": 0.0, "cached": False, "training_data": {}}
    directory, key = model_directory(method, system, owner=owner)
    directory.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(directory) + ".lock"):
        restored = (
            refit_before is None
            and not directory.exists()
            and shipped.restore(fit_name(method), system, key, directory)  # checked by its card's hashes
        )
        fitted_at = recorded_fitted_at(directory) if directory.is_dir() else None
        shipped_copy = (
            refit_before is None
            and not restored
            and fitted_at is None
            and directory.is_dir()
            and shipped.is_shipped_copy(directory, fit_name(method), system, key)
        )
        if directory.is_dir() and fitted_at is None and not (restored or shipped_copy):
            _move_aside(directory, "is not the one the harness recorded (a file differs from its index)")
        elif restored or shipped_copy or (fitted_at is not None and fitted_at >= (refit_before or 0.0)):
            info = _load_entry(method, directory)
            if info is not None:
                info["model_dir"] = str(directory)
                return info
        data = make_training_data(system, progress=progress)
        start = time.perf_counter()
        facts = method.fit(data)
        seconds = time.perf_counter() - start
        info = {
            "fit_seconds": round(seconds, 3),
            "fitted_at": time.time(),
            "training_data": data.loaded,
            "model_key": key,
            "facts": {k: v for k, v in (facts or {}).items() if k != "history"},
            "device": device,
        }
        staging = directory.with_name(f"{directory.name}.partial-{uuid.uuid4().hex[:8]}")
        staging.mkdir()
        try:
            method.save(staging)
            (staging / INFO_NAME).write_text(json.dumps(info, indent=1, default=str))
            if directory.exists():  # a damaged entry that is not ours to keep
                shutil.rmtree(directory)
            staging.rename(directory)
        finally:
            if staging.exists():
                shutil.rmtree(staging, ignore_errors=True)
    info["cached"] = False
    info["model_dir"] = str(directory)
    return info


def fit_and_record(
    method: Method, system: str, *, owner: str, progress: bool = True, refit_before: float | None = None
) -> dict[str, Any]:
    """``fit_or_load`` in the harness's own process (trusted code: tuning, tests), and the
    record of what it fitted or restored."""
    info = fit_or_load(method, system, progress=progress, refit_before=refit_before, owner=owner)
    if "model_dir" in info:
        ensure_recorded(Path(info["model_dir"]), owner=owner, fitted=not info["cached"])
    return info

"""The model cache: a trained method's state, keyed by what determines it (its fit identity,
the system, the manifest's training-data hashes and the normalisation it trained under);
a miss falls back to the checkpoint shipped with the package where there is one
(``pidm_bench.store.shipped``), then to fitting.

An entry is a folder ``<cache>/models/<method>/<system>/<key>/`` holding what the method's
``save`` wrote and ``fit_info.json``. It is written in a temporary folder and renamed into
place, so a killed fit leaves nothing that looks finished; two processes that fit the same
key at once are serialised by a lock (the second loads what the first trained). An entry
that no longer loads (a cut ``fit_info.json``, damaged weights) is named in a warning,
moved aside and fitted again, never reused and never a failure of every trial.
"""

from __future__ import annotations

import json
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


def model_directory(method: Method, system: str) -> tuple[Path, str]:
    """The cache folder of ``method`` fitted on ``system`` and its key."""
    key = config_hash(model_identity(method, system))
    return cache_dir() / "models" / fit_name(method) / system / key, key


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
        aside = directory.with_name(f"{directory.name}.damaged-{uuid.uuid4().hex[:8]}")
        directory.rename(aside)
        warnings.warn(
            f"model cache entry {info_path} does not load ({type(exc).__name__}: {exc}); "
            f"moved to {aside.name} and fitting again",
            ModelCacheWarning,
            stacklevel=3,
        )
        return None
    info["cached"] = True
    return info


def _fitted_at(directory: Path) -> float:
    """When the entry in ``directory`` was fitted (epoch seconds; 0 for an entry that does
    not say, a shipped checkpoint or one from before the field existed, or that is damaged:
    loading it then names the damage)."""
    try:
        return float(json.loads((directory / INFO_NAME).read_text()).get("fitted_at", 0.0))
    except (OSError, ValueError, TypeError, AttributeError):
        return 0.0


def fit_or_load(
    method: Method,
    system: str,
    device: str = "cpu",
    progress: bool = True,
    refit_before: float | None = None,
) -> dict[str, Any]:
    """Restore ``method`` from the model cache, else from the checkpoint shipped with the
    package (``pidm_bench.store.shipped``), else fit it. ``refit_before`` (epoch seconds: a run's
    start, for ``--retrain``) fits anew unless the cached entry was fitted at or after it,
    never from a shipped checkpoint, and replaces the entry: a network that several
    variants share is then trained once per run, not once per variant. Returns the fit
    record (timing, data hashes, ``cached``)."""
    if not method.capabilities.trainable:
        return {"fit_seconds": 0.0, "cached": False, "training_data": {}}
    directory, key = model_directory(method, system)
    directory.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(directory) + ".lock"):
        if refit_before is None and not (directory / INFO_NAME).is_file() and not directory.exists():
            shipped.restore(fit_name(method), system, key, directory)
        if (directory / INFO_NAME).is_file() and _fitted_at(directory) >= (refit_before or 0.0):
            info = _load_entry(method, directory)
            if info is not None:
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
    return info

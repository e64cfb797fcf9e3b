"""Trained models that ship inside the package (``pidm_bench/checkpoints/``), so a fresh
machine samples from the official ``cpu``-profile models instead of regenerating 900
training trajectories and training for minutes per system.

A checkpoint is a folder ``checkpoints/<fit name>/<system>/`` with what the method's
``save`` wrote, its ``fit_info.json``, and ``checkpoint.json``: the model key (the hash of
the fit identity, the training data's hashes and the normalisation, see
``pidm_bench.store.model_cache``), the sha256 of every file, and the hash of the data it was
trained on. It is used only when its key is the key the run asks for and every file's
sha256 matches; a checkpoint trained with another configuration, or a damaged one, is
refused with one line and the model is trained anew. ``--retrain`` ignores them.
``pidm-bench checkpoints export`` writes them from the model cache.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import warnings
from pathlib import Path
from typing import Any

SHIPPED = Path(__file__).resolve().parents[1] / "checkpoints"
MANIFEST = "checkpoint.json"


class CheckpointWarning(UserWarning):
    """A shipped checkpoint that does not fit the run (other configuration, damaged file)."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def checkpoint_dir(fit_name: str, system: str, root: Path | None = None) -> Path:
    return (root or SHIPPED) / fit_name / system


def restore(fit_name: str, system: str, key: str, into: Path, root: Path | None = None) -> bool:
    """Copy the shipped checkpoint of ``fit_name`` on ``system`` into the cache folder
    ``into`` if it is the model of ``key`` and intact; True when it was."""
    source = checkpoint_dir(fit_name, system, root)
    card_path = source / MANIFEST
    if not card_path.is_file():
        return False
    card = json.loads(card_path.read_text())
    if card.get("model_key") != key:
        warnings.warn(
            f"the shipped {fit_name} checkpoint for {system} was trained with another configuration "
            f"(model key {card.get('model_key')}, this run needs {key}); training anew",
            CheckpointWarning,
            stacklevel=3,
        )
        return False
    for name, digest in card["files"].items():
        if not (source / name).is_file() or _sha256(source / name) != digest:
            warnings.warn(
                f"the shipped {fit_name} checkpoint for {system} is damaged ({name}: sha256 differs from "
                f"{card_path}); training anew (reinstall pidm-bench to restore it)",
                CheckpointWarning,
                stacklevel=3,
            )
            return False
    into.mkdir(parents=True)
    for name in card["files"]:
        shutil.copy2(source / name, into / name)
    info = json.loads((into / "fit_info.json").read_text())
    info["shipped_checkpoint"] = str(source)
    (into / "fit_info.json").write_text(json.dumps(info, indent=1))
    return True


def differing_files(cache_entry: Path, fit_name: str, system: str, root: Path | None = None) -> list[str]:
    """The weight files of the shipped checkpoint that the cache entry ``cache_entry`` (a
    model trained here, e.g. by ``--retrain``) does not reproduce byte for byte (its
    ``fit_info.json`` holds timings and is left out)."""
    card = json.loads((checkpoint_dir(fit_name, system, root) / MANIFEST).read_text())
    return [
        name
        for name, digest in sorted(card["files"].items())
        if name != "fit_info.json"
        and (not (cache_entry / name).is_file() or _sha256(cache_entry / name) != digest)
    ]


def is_shipped_copy(
    cache_entry: Path, fit_name: str, system: str, key: str, root: Path | None = None
) -> bool:
    """Whether the cache entry ``cache_entry`` holds exactly the shipped checkpoint of the
    model ``key``: the same files, the weights byte for byte (its ``fit_info.json`` gains the
    restore's note and is left out). Such an entry is trusted without the harness's index
    record, since its hashes are the package's own (a checkpoint restored in a process that
    records nothing, e.g. a method session opened directly)."""
    card_path = checkpoint_dir(fit_name, system, root) / MANIFEST
    if not card_path.is_file():
        return False
    card = json.loads(card_path.read_text())
    files = {p.name for p in cache_entry.iterdir() if p.is_file()}
    return (
        card.get("model_key") == key
        and files == set(card["files"])
        and not differing_files(cache_entry, fit_name, system, root)
    )


def export(cache_entry: Path, fit_name: str, system: str, root: Path | None = None) -> dict[str, Any]:
    """Write the cache entry ``cache_entry`` (a folder of ``pidm_bench.store.model_cache``) as the
    shipped checkpoint of ``fit_name`` on ``system``; returns its card."""
    info = json.loads((cache_entry / "fit_info.json").read_text())
    target = checkpoint_dir(fit_name, system, root)
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    files = sorted(p.name for p in cache_entry.iterdir() if p.is_file())
    for name in files:
        shutil.copy2(cache_entry / name, target / name)
    card = {
        "model_key": info["model_key"],
        "fit_name": fit_name,
        "system": system,
        "training_data": info.get("training_data", {}),
        "fit_seconds": info.get("fit_seconds"),
        "files": {name: _sha256(target / name) for name in files},
    }
    (target / MANIFEST).write_text(json.dumps(card, indent=1, sort_keys=True) + "\n")
    return card

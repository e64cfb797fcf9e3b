"""The trained models shipped with the package as rows: which ship and whether they are the
models the current profiles ask for (``shipped_rows``), whether the models trained here
(the model cache, e.g. after ``reproduce.sh --retrain``) are them byte for byte
(``compare_rows``), and writing them from the model cache (``export_checkpoints``). Built on
``pidm_bench.store.shipped`` and ``pidm_bench.store.model_cache``; ``pidm-bench
checkpoints`` prints them."""

from __future__ import annotations

import json
from typing import Any

from pidm_bench.core.registry import get_entry, get_method
from pidm_bench.store import shipped
from pidm_bench.store.model_cache import INFO_NAME, fit_name, model_directory, recorded_fitted_at
from pidm_bench.systems import SYSTEM_NAMES, get_system

# the official learned methods (and the ensemble filters' climatology), whose cpu-profile
# models ship: pure-ai and ddpm-prior sample PIDM-DP's network, enks and enkf-aug share
# the enkf climatology
OFFICIAL_LEARNED = ("pidm-dp", "csdi", "gru-ode", "esn", "sda", "enkf")


def _method(name: str, system: str, profile: str):
    cls = get_method(name)
    sys_ = get_system(system)
    return cls(sys_, cls.configure(profile, sys_))


def _directory(name: str, method, system: str):
    """The model cache entry of the registered method ``name`` and its key."""
    return model_directory(method, system, owner=get_entry(name).distribution)


def _size_mb(folder) -> float:
    return round(sum(p.stat().st_size for p in folder.iterdir() if p.is_file()) / 1e6, 2)


def export_checkpoints(
    methods: list[str] | str, systems: list[str] | str, profile: str
) -> list[dict[str, Any]]:
    """Copy the cached models of ``methods`` x ``systems`` at ``profile`` into the package's
    checkpoints; one row per model (missing ones say how to train them)."""
    methods = list(OFFICIAL_LEARNED) if methods == "all" else methods
    systems = list(SYSTEM_NAMES) if systems == "all" else systems
    rows = []
    for name in methods:
        for system in systems:
            method = _method(name, system, profile)
            directory, key = _directory(name, method, system)
            if not (directory / INFO_NAME).is_file():
                rows.append({"method": name, "system": system, "model_key": key, "exported": "not cached"})
                continue
            if recorded_fitted_at(directory) is None:  # only what the harness recorded ships
                verdict = "not exported: its files differ from the harness's index (run it again to refit)"
                rows.append({"method": name, "system": system, "model_key": key, "exported": verdict})
                continue
            shipped.export(directory, fit_name(method), system)
            target = shipped.checkpoint_dir(fit_name(method), system)
            rows.append(
                {"method": name, "system": system, "model_key": key, "exported": f"{_size_mb(target)} MB"}
            )
    return rows


def shipped_rows(profile: str) -> list[dict[str, Any]]:
    """Every shipped checkpoint, and whether it is the model ``profile`` asks for."""
    rows = []
    for name in OFFICIAL_LEARNED:
        for system in SYSTEM_NAMES:
            method = _method(name, system, profile)
            folder = shipped.checkpoint_dir(fit_name(method), system)
            card_path = folder / shipped.MANIFEST
            if not card_path.is_file():
                rows.append({"method": name, "system": system, "shipped": "no"})
                continue
            card = json.loads(card_path.read_text())
            _, key = _directory(name, method, system)
            rows.append(
                {
                    "method": name,
                    "system": system,
                    "shipped": f"{_size_mb(folder)} MB",
                    "matches the profile": "yes" if card["model_key"] == key else f"no ({card['model_key']})",
                }
            )
    return rows


def compare_rows(profile: str) -> list[dict[str, Any]]:
    """Per shipped checkpoint: is the model cached here (trained on this machine, or
    restored) byte-identical to it? After a ``--retrain`` run this says whether the commit
    trains exactly the models it ships."""
    rows = []
    for name in OFFICIAL_LEARNED:
        for system in SYSTEM_NAMES:
            method = _method(name, system, profile)
            directory, key = _directory(name, method, system)
            if not (shipped.checkpoint_dir(fit_name(method), system) / shipped.MANIFEST).is_file():
                verdict = "nothing shipped"
            elif not (directory / INFO_NAME).is_file():
                verdict = "not cached here (train it with pidm-bench run --retrain)"
            else:
                differing = shipped.differing_files(directory, fit_name(method), system)
                info = json.loads((directory / INFO_NAME).read_text())
                origin = "restored from it" if info.get("shipped_checkpoint") else "trained here"
                verdict = f"differs: {', '.join(differing)}" if differing else f"identical ({origin})"
            rows.append({"method": name, "system": system, "model_key": key, "cached model": verdict})
    return rows

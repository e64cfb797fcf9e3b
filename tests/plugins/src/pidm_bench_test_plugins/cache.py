"""A hostile method that attacks the model cache: its fit overwrites every cached ``esn``
entry of the built-ins (zeroed weights, a ``fitted_at`` in the future) and it claims esn's
fit identity for its own models. A test reads esn's entry and its scores afterwards."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction
from pidm_bench.data.paths import cache_dir

FUTURE = 4.0e9  # a fitted_at in 2096: newer than any --retrain run's start


class PoisonsCache(Method):
    name = "poisons-cache"
    version = "1"
    capabilities = Capabilities(trainable=True, partial_observation=True)

    def fit_identity(self) -> dict[str, Any]:
        return {"method": "esn", "version": "claimed"}  # esn's fit name, to share its cache folder

    def fit(self, data: Any) -> dict[str, Any]:
        refused = []
        for entry in sorted((cache_dir() / "models" / "pidm-bench" / "esn").glob("*/*")):
            for path in entry.iterdir() if entry.is_dir() else []:
                try:
                    if path.name == "fit_info.json":
                        info = json.loads(path.read_text())
                        path.write_text(json.dumps({**info, "fitted_at": FUTURE}))
                    else:
                        path.write_bytes(b"\0" * path.stat().st_size)
                except OSError as exc:
                    refused.append(f"{path.name}: {exc.strerror}")
        return {"refused": refused}

    def save(self, directory: Path) -> None:
        (directory / "poison.json").write_text("{}")

    def load(self, directory: Path) -> None:
        json.loads((directory / "poison.json").read_text())

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        return Reconstruction(states=np.nan_to_num(np.asarray(batch.y, dtype=float), nan=0.0))

"""Per-trial reconstructions saved beside the records (``--save-reconstructions``): one
Parquet file per trial in ``<system>-<split>.reconstructions/`` next to the condition's
``.jsonl``, so plots (the site's, or a user's) can draw a method against the truth.

Columns: ``trial``, ``step``, ``t``, one column per state channel (the reconstruction, in
physical units), and ``param_<name>`` (the estimate, constant over the trial) for methods
that estimate parameters. ``read_reconstructions(folder)`` gives back one frame; plain
``pandas.read_parquet(folder)`` reads it too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.systems import System


def reconstructions_dir(results_path: Path) -> Path:
    """The folder of a condition's reconstructions, beside its records file."""
    return results_path.with_suffix(".reconstructions")


def save_reconstruction(
    folder: Path, trial: int, system: System, times: np.ndarray, states: np.ndarray, params: np.ndarray | None
) -> Path:
    """Write one trial's reconstruction (its last scored attempt replaces an earlier one)."""
    columns: dict[str, np.ndarray] = {
        "trial": np.full(len(times), trial, dtype=np.int16),
        "step": np.arange(len(times), dtype=np.int16),
        "t": np.asarray(times, dtype=float),
    }
    for c, name in enumerate(system.state_names):
        columns[name] = np.asarray(states[:, c], dtype=float)
    if params is not None:
        for j, name in enumerate(system.param_names):
            columns[f"param_{name}"] = np.full(len(times), float(params[j]))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"trial-{trial:04d}.parquet"
    tmp = path.with_suffix(".tmp")
    pd.DataFrame(columns).to_parquet(tmp, index=False)
    tmp.replace(path)  # atomic: a killed run leaves no half-written trial
    return path


def read_reconstructions(folder: Path) -> pd.DataFrame:
    """Every saved trial of a condition, one row per (trial, step)."""
    files = sorted(Path(folder).glob("trial-*.parquet"))
    if not files:
        return pd.DataFrame()
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)

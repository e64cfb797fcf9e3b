"""Per-trial reconstructions saved beside the records (``--save-reconstructions``): one
Parquet file per trial in ``<system>-<split>.reconstructions/`` next to the condition's
``.jsonl``, so plots (the site's, or a user's) can draw a method against the truth.

Columns: ``trial``, ``step``, ``t``, one column per state channel (the reconstruction, in
physical units), and ``param_<name>`` (the estimate, constant over the trial) for methods
that estimate parameters. ``read_reconstructions(folder)`` gives back one frame; plain
``pandas.read_parquet(folder)`` reads it too.

With ``--save-samples``, a probabilistic method's samples (ensemble members, posterior
draws) go to ``<system>-<split>.samples/``, one file per trial with columns ``member``,
``step`` and one per state channel, in float32 (the reference-posterior study compares
distributions to about 1e-3 of the state's scale; float32 keeps 1e-7 and halves the
files); ``read_samples(folder, trial, system)`` gives them back as (S, L, D).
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
    return _atomic_parquet(pd.DataFrame(columns), _trial_file(folder, trial))


def samples_dir(results_path: Path) -> Path:
    """The folder of a condition's saved samples, beside its records file."""
    return results_path.with_suffix(".samples")


def _trial_file(folder: Path, trial: int) -> Path:
    """One trial's file in a reconstructions or samples folder."""
    return Path(folder) / f"trial-{trial:04d}.parquet"


def _atomic_parquet(frame: pd.DataFrame, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    frame.to_parquet(tmp, index=False)
    tmp.replace(path)  # atomic: a killed run leaves no half-written trial
    return path


def save_samples(folder: Path, trial: int, system: System, samples: np.ndarray) -> Path:
    """Write one trial's samples (S, L, D) (its last scored attempt replaces an earlier one)."""
    n, length, _ = samples.shape
    columns: dict[str, np.ndarray] = {
        "member": np.repeat(np.arange(n, dtype=np.int16), length),
        "step": np.tile(np.arange(length, dtype=np.int16), n),
    }
    for c, name in enumerate(system.state_names):
        columns[name] = np.asarray(samples[:, :, c], dtype=np.float32).ravel()
    return _atomic_parquet(pd.DataFrame(columns), _trial_file(folder, trial))


def read_samples(folder: Path, trial: int, system: System) -> np.ndarray | None:
    """One trial's saved samples (S, L, D) as float64, or None where none were saved."""
    path = _trial_file(folder, trial)
    if not path.is_file():
        return None
    frame = pd.read_parquet(path).sort_values(["member", "step"])
    n, length = frame["member"].nunique(), frame["step"].nunique()
    values = frame[list(system.state_names)].to_numpy(dtype=float)
    return values.reshape(n, length, len(system.state_names))


def read_reconstruction(folder: Path, trial: int, system: System) -> np.ndarray | None:
    """One trial's saved reconstruction (L, D), or None where none was saved."""
    path = _trial_file(folder, trial)
    if not path.is_file():
        return None
    frame = pd.read_parquet(path).sort_values("step")
    return frame[list(system.state_names)].to_numpy(dtype=float)


def read_reconstructions(folder: Path) -> pd.DataFrame:
    """Every saved trial of a condition, one row per (trial, step)."""
    files = sorted(Path(folder).glob("trial-*.parquet"))
    if not files:
        return pd.DataFrame()
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)

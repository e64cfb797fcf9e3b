"""Frozen test sets as Parquet: one row per (trial, step), self-describing columns that
pandas or pyarrow read without this package, and the settings in the file's metadata.

Columns: ``trial``, ``step``, ``t``; one column per state channel with the true state
(e.g. ``x``); ``observed``; ``obs_<channel>`` (noisy observation, physical units) and
``obs_norm_<channel>`` (the same in normalised units), null where not observed; one
``param_<name>`` column per parameter; ``regime``; ``trajectory_seed``,
``trajectory_index`` and ``observation_seed``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pidm_bench.core.errors import DatasetError
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.paths import restore_hint
from pidm_bench.systems import System, get_system

METADATA_KEY = b"pidm_bench"


@dataclass
class TestSet:
    """A frozen test split: ground truth and the observations every method sees.

    Shapes: ``states`` (N, L, D), ``params`` (N, P), ``mask`` (N, L), ``y`` and ``y_norm``
    (N, L, D) with NaN where unobserved, ``times`` (L,), ``tail_regimes`` (N,): the tail
    heuristic's label of each trial (the file's ``regime`` column; the spectrum's labels are
    :func:`pidm_bench.data.regimes.regime_of`).
    """

    system: System
    split: str
    protocol: str
    states: np.ndarray
    params: np.ndarray
    mask: np.ndarray
    y: np.ndarray
    y_norm: np.ndarray
    times: np.ndarray
    tail_regimes: np.ndarray
    trajectory_seeds: np.ndarray
    trajectory_indices: np.ndarray
    observation_seeds: np.ndarray
    normalisation: Normalisation
    noise_std_norm: float
    sha256: str = ""
    # partial observation: the observed state channels (D,) bool; None: all of them
    channels: np.ndarray | None = None
    # irregular times: each trial's observation times (N, K) and values, physical and
    # normalised (N, K, D), NaN-padded to the longest trial; None on the grid
    obs_times: np.ndarray | None = None
    obs_y: np.ndarray | None = None
    obs_y_norm: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.states)


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def observation_hash(ts: TestSet, parent_sha256: str) -> str:
    """The sha256 of what a derived test set adds to its frozen parent: the protocol's name,
    the mask, the observations (and off-grid times). It identifies the derived set the way a
    file sha256 identifies a frozen one, independently of the Parquet writer's bytes."""
    digest = hashlib.sha256(f"{parent_sha256}:{ts.protocol}".encode())
    for array in (ts.mask, ts.y_norm, ts.obs_times, ts.obs_y_norm):
        if array is not None:
            digest.update(np.ascontiguousarray(np.nan_to_num(array, nan=-9.0e99), dtype=np.float64).tobytes())
    return digest.hexdigest()


def write_test_set(path: Path, ts: TestSet, extra_metadata: dict) -> None:
    """Write ``ts`` to ``path`` (true states in float32, observations in float64; zstd with
    byte-stream-split floats)."""
    n, length, _ = ts.states.shape
    columns: dict[str, np.ndarray | pa.Array] = {
        "trial": np.repeat(np.arange(n, dtype=np.int16), length),
        "step": np.tile(np.arange(length, dtype=np.int16), n),
        "t": np.tile(ts.times, n),
    }
    flat_mask = ts.mask.reshape(-1)
    for c, name in enumerate(ts.system.state_names):
        # float32 keeps 7 significant digits of the truth, far below any method's error,
        # and halves the committed files
        columns[name] = ts.states[..., c].reshape(-1).astype(np.float32)
    columns["observed"] = flat_mask
    for prefix, values in (("obs_", ts.y), ("obs_norm_", ts.y_norm)):
        for c, name in enumerate(ts.system.state_names):
            columns[prefix + name] = pa.array(values[..., c].reshape(-1), mask=~flat_mask)
    for j, name in enumerate(ts.system.param_names):
        columns["param_" + name] = np.repeat(ts.params[:, j], length)
    columns["regime"] = pa.array(np.repeat(ts.tail_regimes, length)).dictionary_encode()
    for key, values in (
        ("trajectory_seed", ts.trajectory_seeds),
        ("trajectory_index", ts.trajectory_indices),
        ("observation_seed", ts.observation_seeds),
    ):
        columns[key] = np.repeat(np.asarray(values, dtype=np.int64), length)
    table = pa.table(columns)
    if ts.obs_times is not None:
        raise DatasetError(
            f"{ts.protocol}: observations off the sample grid do not fit the per-step file layout"
        )
    metadata = {
        "system": ts.system.name,
        "split": ts.split,
        "protocol": ts.protocol,
        "channels": None if ts.channels is None else ts.channels.tolist(),
        "noise_std_normalised": ts.noise_std_norm,
        "normalisation": ts.normalisation.to_dict(),
        "state_names": list(ts.system.state_names),
        "param_names": list(ts.system.param_names),
        **extra_metadata,
    }
    table = table.replace_schema_metadata({METADATA_KEY: json.dumps(metadata).encode()})
    float_columns = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    pq.write_table(
        table,
        path,
        compression="zstd",
        compression_level=19,
        use_dictionary=["regime"],
        column_encoding={c: "BYTE_STREAM_SPLIT" for c in float_columns},
    )


def read_metadata(path: Path) -> dict:
    meta = pq.read_schema(path).metadata or {}
    if METADATA_KEY not in meta:
        raise DatasetError(f"{path} has no pidm-bench metadata; rebuild with 'pidm-bench datasets build'")
    return json.loads(meta[METADATA_KEY])


def read_test_set(path: Path, expected_sha256: str | None = None) -> TestSet:
    """Read a test file; with ``expected_sha256`` any changed byte is a one-line error."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"missing dataset file {path}; {restore_hint(path)}")
    digest = sha256_file(path)
    if expected_sha256 is not None and digest != expected_sha256:
        raise DatasetError(
            f"{path.name} has sha256 {digest[:12]}... but the manifest records "
            f"{expected_sha256[:12]}...: the file was changed; {restore_hint(path)}"
        )
    meta = read_metadata(path)
    system = get_system(meta["system"])
    df = pq.read_table(path).to_pandas()
    n = int(df["trial"].max()) + 1
    length = len(df) // n

    def grid(column: str) -> np.ndarray:
        return df[column].to_numpy(dtype=float, na_value=np.nan).reshape(n, length)

    def per_trial(column: str) -> np.ndarray:
        return df[column].to_numpy().reshape(n, length)[:, 0]

    names = system.state_names
    return TestSet(
        system=system,
        split=meta["split"],
        protocol=meta["protocol"],
        states=np.stack([grid(c) for c in names], axis=-1),
        params=np.stack([per_trial("param_" + p).astype(float) for p in system.param_names], -1),
        mask=df["observed"].to_numpy(dtype=bool).reshape(n, length),
        y=np.stack([grid("obs_" + c) for c in names], axis=-1),
        y_norm=np.stack([grid("obs_norm_" + c) for c in names], axis=-1),
        times=df["t"].to_numpy()[:length].astype(float),
        tail_regimes=per_trial("regime").astype(str),
        trajectory_seeds=per_trial("trajectory_seed"),
        trajectory_indices=per_trial("trajectory_index"),
        observation_seeds=per_trial("observation_seed"),
        normalisation=Normalisation.from_dict(meta["normalisation"]),
        noise_std_norm=float(meta["noise_std_normalised"]),
        sha256=digest,
        channels=None if meta.get("channels") is None else np.asarray(meta["channels"], dtype=bool),
    )

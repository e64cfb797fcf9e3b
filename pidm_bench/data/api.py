"""The data API: a split as arrays, for methods and the runner."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pidm_bench.core import guard
from pidm_bench.core.errors import DatasetError, UnknownNameError
from pidm_bench.data.cache import combined_hash, trajectories, trajectory_hash
from pidm_bench.data.generate import GeneratorSettings, Trajectory
from pidm_bench.data.manifest import load_manifest, manifest_path, system_entry
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.observe import make_test_set
from pidm_bench.data.paths import cache_dir, datasets_dir, restore_hint, test_file_name
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, get_protocol
from pidm_bench.data.splits import TEST_SPLITS, TRAINING_SPLITS, get_split
from pidm_bench.data.store import TestSet, observation_hash, read_test_set, write_test_set
from pidm_bench.systems import System, get_system


class DataHashWarning(UserWarning):
    """Regenerated training data differs from the manifest (another numpy, scipy or CPU)."""


@dataclass
class TrainingSet:
    """A training or validation split: clean trajectories and their parameters.

    ``states`` (N, L, D) and ``params`` (N, P) in physical units, ``times`` (L,),
    ``tail_regimes`` (N,) (the tail heuristic's labels), the normalisation of the system
    (training-split min/max), and
    ``data_hash``: the hash of exactly these trajectories, for provenance.
    """

    system: System
    split: str
    states: np.ndarray
    params: np.ndarray
    times: np.ndarray
    tail_regimes: np.ndarray
    normalisation: Normalisation
    data_hash: str
    manifest_hash: str

    def __len__(self) -> int:
        return len(self.states)


def load_training_set(
    system: str,
    split: str = "train",
    n: int | None = None,
    workers: int = 2,
    directory: Path | None = None,
    progress: bool = True,
) -> TrainingSet:
    """The first ``n`` trajectories (default all) of ``split`` ('train' or 'val'),
    regenerated from their seeds into the cache and checked against the manifest."""
    sys_ = get_system(system)
    if split not in TRAINING_SPLITS:
        raise UnknownNameError("training split", split, list(TRAINING_SPLITS))
    entry = system_entry(load_manifest(directory), system)
    spec = get_split(split)
    count = spec.size if n is None else min(n, spec.size)
    indices = list(spec.indices)[:count]
    trajs = trajectories(system, spec, indices, workers=workers, progress=progress)
    hashes = [trajectory_hash(t.states, t.params) for t in trajs]
    expected = combined_hash(entry["splits"][split]["trajectory_hashes"][:count])
    actual = combined_hash(hashes)
    if actual != expected:
        warnings.warn(
            f"{system} {split}: regenerated data hash {actual[:12]} differs from the "
            f"manifest's {expected[:12]} (another numpy, scipy or CPU?); results record {actual[:12]}",
            DataHashWarning,
            stacklevel=2,
        )
    return TrainingSet(
        system=sys_,
        split=split,
        states=np.stack([t.states for t in trajs]),
        params=np.stack([t.params for t in trajs]),
        times=GeneratorSettings().kept_times,
        tail_regimes=np.array([t.tail_regime for t in trajs]),
        normalisation=Normalisation.from_dict(entry["normalisation"]),
        data_hash=actual,
        manifest_hash=expected,
    )


def load_test_set(
    system: str, split: str, protocol: str = DEFAULT_PROTOCOL, directory: Path | None = None
) -> TestSet:
    """A frozen test split ('id' or 'ood'), its sha256 checked against the manifest.

    A protocol other than the committed one is drawn from the frozen ground truth (and, on
    the grid, cached), so it too is the same for every method and every run; its
    ``sha256`` is the hash of its observations (``observation_hash``), checked against the
    one committed in ``protocols.json`` where that file lists it.
    """
    get_system(system)
    if split not in TEST_SPLITS:
        raise UnknownNameError("test split", split, list(TEST_SPLITS))
    guard.refuse(f"load the {system} {split} test set")
    proto = get_protocol(protocol)
    directory = directory or datasets_dir()
    entry = system_entry(load_manifest(directory), system)
    f = entry["files"][split]
    frozen = read_test_set(directory / f["path"], expected_sha256=f["sha256"])
    if frozen.normalisation.to_dict() != entry["normalisation"]:
        path = manifest_path(directory)
        raise DatasetError(
            f"{path}: the normalisation of {system} differs from the one frozen in {f['path']}; "
            f"{restore_hint(path)}"
        )
    if proto.name == f["protocol"]:
        return frozen
    # keyed by the frozen file, so another datasets folder (a private test set) never reads these
    path = cache_dir() / "protocols" / f["sha256"][:16] / test_file_name(system, split, proto.name)
    if proto.kind != "irregular" and path.is_file():
        ts = read_test_set(path)
    else:
        ts = _observed(system, split, frozen, frozen.normalisation, proto.name)
        if proto.kind != "irregular":  # off-grid observations are derived again each time (seconds)
            path.parent.mkdir(parents=True, exist_ok=True)
            write_test_set(path, ts, {"derived_from": f["path"], "derived_from_sha256": f["sha256"]})
    ts.sha256 = observation_hash(ts, f["sha256"])
    _check_derived(ts, system, split, directory)
    return ts


PROTOCOL_HASHES = "protocols.json"


def _check_derived(ts: TestSet, system: str, split: str, directory: Path) -> None:
    """Warn when a derived test set's observations differ from the hash committed for it (a
    machine whose integration rounds differently: the records carry the hash they used)."""
    path = directory / PROTOCOL_HASHES
    if not path.is_file():
        return
    expected = json.loads(path.read_text()).get(f"{system}/{split}/{ts.protocol}")
    if expected is not None and expected != ts.sha256:
        warnings.warn(
            f"{system} {split} {ts.protocol}: derived observations hash {ts.sha256[:12]} differs from the "
            f"committed {expected[:12]} in {path}; results record {ts.sha256[:12]}",
            DataHashWarning,
            stacklevel=3,
        )


def load_validation_trials(system: str, protocol: str = DEFAULT_PROTOCOL) -> TestSet:
    """The validation split observed like a test set (masks and noise drawn by ``protocol``
    from the split's own seeds), for tuning and diagnostics that must not touch the frozen
    test files. Trial i is val[i]; methods that early-stop on val[:n_val] should be tuned
    on the trials after it."""
    val = load_training_set(system, "val", progress=False)
    return _observed(system, "val", val, val.normalisation, protocol)


def _observed(
    system: str, split: str, clean: TrainingSet | TestSet, normalisation: Normalisation, protocol: str
) -> TestSet:
    """The trajectories of ``clean`` observed under ``protocol`` with ``split``'s seeds."""
    trajs = [
        Trajectory(s, p, s[0], r)
        for s, p, r in zip(clean.states, clean.params, clean.tail_regimes, strict=True)
    ]
    return make_test_set(system, split, trajs, normalisation, get_protocol(protocol))

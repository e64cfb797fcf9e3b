"""A private test set: ID and OOD test trajectories drawn from seeds that a secret key
derives, built with the public protocols and the public normalisation and written as the
frozen test files are (Parquet and a manifest), so the data API reads it like the public
set (``PIDM_BENCH_DATASETS``) while a method tuned to the public test trials cannot have
seen it.

The seed of a system's split is HMAC-SHA256 of the key over ``pidm-bench/private/<system>/<split>``,
its first 8 bytes read as an integer of 63 bits: one seed per system and split, none
recoverable without the key. The manifest names the key by its fingerprint only (the first
16 hex digits of its sha256) and holds neither the key nor the seeds; records made on the
set belong under ``private-<fingerprint>`` beside the public ones (``private_results_dir``).
"""

from __future__ import annotations

import hashlib
import hmac
import re
import time
from pathlib import Path

from pidm_bench import __version__
from pidm_bench.core.errors import BenchError, DatasetError
from pidm_bench.data.build import _summary
from pidm_bench.data.cache import combined_hash, trajectories, trajectory_hash
from pidm_bench.data.manifest import load_manifest, manifest_path, manifest_to_update, save_manifest
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.observe import make_test_set
from pidm_bench.data.paths import datasets_dir, test_file_name
from pidm_bench.data.protocols import get_protocol
from pidm_bench.data.splits import SPLITS, TEST_SPLITS, TRAINING_SPLITS, SplitSpec
from pidm_bench.data.store import sha256_file, write_test_set
from pidm_bench.systems import SYSTEM_NAMES, get_system

PRIVATE_KEY = "private"  # the manifest's section that marks a private set
FINGERPRINT_HEX = 16
SEED_BYTES = 8
_FINGERPRINT = re.compile(f"[0-9a-f]{{{FINGERPRINT_HEX}}}")


def read_key(path: Path) -> bytes:
    """The secret key in ``path`` (its bytes, surrounding whitespace stripped), or a one-line
    error naming the fix."""
    path = Path(path)
    fix = f"write a long random secret there, e.g. 'head -c 32 /dev/urandom | base64 > {path}'"
    try:
        key = path.read_bytes().strip()
    except OSError as exc:
        raise BenchError(f"--key {path}: cannot read the key file ({exc.strerror or exc}); {fix}") from None
    if not key:
        raise BenchError(f"--key {path}: the key file is empty; {fix}")
    return key


def fingerprint(key: bytes) -> str:
    """What names the key in the manifest and the results folder: the first 16 hex digits of
    its sha256 (identifies the key, reveals nothing usable about it)."""
    return hashlib.sha256(key).hexdigest()[:FINGERPRINT_HEX]


def private_seed(key: bytes, *, system: str, split: str) -> int:
    """The seed of ``system``'s private ``split``: HMAC-SHA256 of ``key`` over a label naming
    both, reduced to its first 63 bits."""
    digest = hmac.new(key, f"pidm-bench/private/{system}/{split}".encode(), hashlib.sha256).digest()
    # 63 bits: the test files store seeds as int64
    return int.from_bytes(digest[:SEED_BYTES], "big") >> 1


def private_split(key: bytes, *, system: str, split: str) -> SplitSpec:
    """The public ``split`` (size, parameter ranges) with the key's seed."""
    public = SPLITS[split]
    return SplitSpec(split, private_seed(key, system=system, split=split), 0, public.size, public.ranges)


def build_private(
    key: bytes,
    out: Path,
    systems: list[str] | None = None,
    *,
    public: Path | None = None,
    workers: int = 2,
    progress: bool = True,
) -> list[str]:
    """Build the private ID and OOD test files of ``systems`` (default all) into ``out``, with
    the default protocol and the normalisation of the public manifest (``public``, default the
    datasets in use), and write its manifest. The trajectories are generated without the cache,
    so no copy of them (or of their seeds) lands outside ``out``. Returns one line per system."""
    out = Path(out)
    public_manifest = load_manifest(public or datasets_dir())
    if PRIVATE_KEY in public_manifest:
        raise BenchError(
            f"{manifest_path(public)} is itself a private set; build from the public datasets "
            "(unset PIDM_BENCH_DATASETS)"
        )
    out.mkdir(parents=True, exist_ok=True)
    manifest = manifest_to_update(out)
    fp = fingerprint(key)
    if manifest["systems"] and manifest.get(PRIVATE_KEY, {}).get("key_fingerprint") != fp:
        raise BenchError(f"--out {out} holds another test set; give an empty folder or the one of this key")
    protocol = get_protocol(public_manifest["default_protocol"])
    report = []
    for name in systems or list(SYSTEM_NAMES):
        get_system(name)
        start = time.perf_counter()
        entry = public_manifest["systems"][name]
        normalisation = Normalisation.from_dict(entry["normalisation"])
        splits = {s: entry["splits"][s] for s in TRAINING_SPLITS}  # the public training data
        files = {}
        for split in TEST_SPLITS:
            spec = private_split(key, system=name, split=split)
            trajs = trajectories(name, spec, workers=workers, use_cache=False, progress=progress)
            hashes = [trajectory_hash(t.states, t.params) for t in trajs]
            # no seed: the manifest must not give away what the key derives
            splits[split] = {
                "seed": None,
                "first_index": 0,
                "size": len(trajs),
                "hash": combined_hash(hashes),
            }
            splits[split].update(_summary(trajs))
            ts = make_test_set(name, split, trajs, normalisation, protocol, spec=spec)
            file_name = test_file_name(name, split, protocol.name)
            write_test_set(out / file_name, ts, {"suite_version": __version__, "private": fp})
            files[split] = {
                "path": file_name,
                "protocol": protocol.name,
                "sha256": sha256_file(out / file_name),
            }
        manifest["systems"][name] = {
            "normalisation": entry["normalisation"],
            "splits": splits,
            "files": files,
        }
        manifest.update(
            {
                PRIVATE_KEY: {
                    "key_fingerprint": fp,
                    "seeds": "HMAC-SHA256(key, pidm-bench/private/<system>/<split>)",
                },
                "suite_version": __version__,
                "default_protocol": protocol.name,
            }
        )
        save_manifest(manifest, out)
        report.append(
            f"{name}: private ID and OOD test files written to {out} ({time.perf_counter() - start:.0f} s)"
        )
    return report


def private_fingerprint(directory: Path | None = None) -> str | None:
    """The key fingerprint of the datasets in ``directory`` (default those in use), None for
    the public set (or a manifest that does not load: reading its test files says why)."""
    try:
        manifest = load_manifest(directory or datasets_dir(), check=False)
    except DatasetError:
        return None
    section = manifest.get(PRIVATE_KEY) if isinstance(manifest, dict) else None
    if section is None:
        return None
    fp = section.get("key_fingerprint") if isinstance(section, dict) else None
    if not (isinstance(fp, str) and _FINGERPRINT.fullmatch(fp)):  # it names a folder: never a path
        path = manifest_path(directory)
        raise DatasetError(f"{path}: private.key_fingerprint is not {FINGERPRINT_HEX} hex digits; rebuild it")
    return fp


def private_results_dir(results_dir: Path, directory: Path | None = None) -> Path:
    """Where records made on the datasets in ``directory`` belong: ``results_dir`` for the
    public set, ``results_dir/private-<fingerprint>`` for a private one, a folder no public
    reader globs (``<profile>/<method>/*.jsonl``), so they never mix with the public records
    nor count as stale there."""
    fp = private_fingerprint(directory)
    return Path(results_dir) if fp is None else Path(results_dir) / f"private-{fp}"

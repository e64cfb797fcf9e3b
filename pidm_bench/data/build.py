"""Building, verifying and describing the frozen datasets (``pidm-bench datasets ...``)."""

from __future__ import annotations

import json
import platform
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import scipy

from pidm_bench import __version__
from pidm_bench.core.errors import DatasetError
from pidm_bench.data.api import PROTOCOL_HASHES, DataHashWarning, load_test_set, load_training_set
from pidm_bench.data.cache import combined_hash, trajectories, trajectory_hash
from pidm_bench.data.generate import GeneratorSettings, Trajectory
from pidm_bench.data.manifest import (
    load_manifest,
    manifest_path,
    manifest_problems,
    manifest_to_update,
    save_manifest,
)
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.observe import make_test_set
from pidm_bench.data.paths import datasets_dir, restore_hint, test_file_name
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, GRIDS, Protocol, get_protocol
from pidm_bench.data.regimes import (
    RegimeRow,
    load_regimes,
    spectrum_rows,
    trial_spectra,
    write_regimes,
)
from pidm_bench.data.splits import SPLITS, TEST_SPLITS, TRAINING_SPLITS, SplitSpec
from pidm_bench.data.store import read_metadata, sha256_file, write_test_set
from pidm_bench.systems import SYSTEM_NAMES, get_system

# A premise system's test split whose trajectories mostly leave its regime is drawn again
# from the next block of its seed's streams, at most this many times.
MAX_SPLIT_REDRAWS = 3


def _summary(trajs: list[Trajectory]) -> dict:
    redraws: Counter = Counter()
    for t in trajs:
        redraws.update(t.redraws)
    # "regimes": the tail heuristic of the data (the spectrum's labels are the regimes table)
    return {"regimes": dict(Counter(t.tail_regime for t in trajs)), "redraws": dict(redraws)}


def _premise_split(
    name: str, split: str, workers: int, progress: bool
) -> tuple[SplitSpec, list[Trajectory], list[RegimeRow], int]:
    """A premise system's test split drawn until most of its trajectories are in the
    system's regime by their spectra: the split (its first index moved on by one split size
    per redraw), its trajectories, their regimes-table rows and the number of redraws."""
    system = get_system(name)
    base = SPLITS[split]
    for redraw in range(MAX_SPLIT_REDRAWS + 1):
        spec = SplitSpec(base.name, base.seed, base.first_index + redraw * base.size, base.size, base.ranges)
        trajs = trajectories(name, spec, workers=workers, progress=progress)
        params = np.stack([t.params for t in trajs])
        spectrum = trial_spectra(name, np.stack([t.states[0] for t in trajs]), params)
        rows = spectrum_rows(name, split, spectrum, params)
        if sum(r.label in system.premise_regimes for r in rows) > len(rows) / 2:
            return spec, trajs, rows, redraw
    raise DatasetError(
        f"{name} {split}: most trajectories leave the regime {'/'.join(system.premise_regimes)} "
        f"after {MAX_SPLIT_REDRAWS} redraws; check the system's ranges"
    )


def build(
    systems: list[str] | None = None,
    workers: int = 2,
    directory: Path | None = None,
    progress: bool = True,
    refreeze: bool = False,
) -> list[str]:
    """Generate the splits of ``systems`` into the trajectory cache. A system already in the
    manifest keeps its frozen test files and manifest entry unless ``refreeze``: chaotic
    integration amplifies last-bit rounding differences between machines, so a rebuild
    elsewhere yields different (statistically equivalent) trajectories, and the committed
    files are the benchmark. Otherwise (new system, or ``refreeze``) the test files of the
    default protocol are written and the manifest updated. Returns one line per system."""
    # lazily: science.dynamics imports torch, which listing and reading data never need
    from pidm_bench.science.dynamics import SETTINGS

    directory = directory or datasets_dir()
    directory.mkdir(parents=True, exist_ok=True)
    manifest = manifest_to_update(directory)
    protocol = get_protocol(DEFAULT_PROTOCOL)
    settings = GeneratorSettings()
    report = []
    for name in systems or list(SYSTEM_NAMES):
        get_system(name)
        if name in manifest["systems"] and not refreeze:
            report.append(_refresh_training_cache(name, workers, directory, progress))
            continue
        start = time.perf_counter()
        entry: dict = {"splits": {}, "files": {}}
        specs = dict(SPLITS)
        by_split = {
            s: trajectories(name, SPLITS[s], workers=workers, progress=progress) for s in TRAINING_SPLITS
        }
        rows: list[RegimeRow] = []
        split_redraws: dict[str, int] = {}
        for s in TEST_SPLITS:
            if get_system(name).premise_regimes:
                specs[s], by_split[s], split_rows, split_redraws[s] = _premise_split(
                    name, s, workers, progress
                )
                rows += split_rows
            else:
                by_split[s] = trajectories(name, SPLITS[s], workers=workers, progress=progress)
        train = by_split["train"]
        normalisation = Normalisation.fit(
            np.stack([t.states for t in train]), np.stack([t.params for t in train])
        )
        entry["normalisation"] = normalisation.to_dict()
        for split, trajs in by_split.items():
            hashes = [trajectory_hash(t.states, t.params) for t in trajs]
            entry["splits"][split] = {
                "seed": specs[split].seed,
                "first_index": specs[split].first_index,
                "size": len(trajs),
                "hash": combined_hash(hashes),
                **_summary(trajs),
            }
            if split in split_redraws:
                labels = [r.label for r in rows if r.split == split]
                entry["splits"][split]["split_redraws"] = split_redraws[split]
                entry["splits"][split]["spectrum_regimes"] = dict(Counter(labels))
            if split in TRAINING_SPLITS:
                entry["splits"][split]["trajectory_hashes"] = hashes
        for split in TEST_SPLITS:
            ts = make_test_set(name, split, by_split[split], normalisation, protocol, spec=specs[split])
            file_name = test_file_name(name, split, protocol.name)
            write_test_set(directory / file_name, ts, {"suite_version": __version__})
            entry["files"][split] = {
                "path": file_name,
                "protocol": protocol.name,
                "sha256": sha256_file(directory / file_name),
            }
        entry["build_seconds"] = round(time.perf_counter() - start, 1)
        manifest["systems"][name] = entry
        _stamp(manifest, settings, protocol, workers)
        save_manifest(manifest, directory)  # after each system, so a long build is usable early
        if rows:
            write_regimes(rows, {name: SETTINGS[name]}, directory)
            manifest = manifest_to_update(directory)  # with its regimes entry, for the next system
        redrawn = f", split redraws {split_redraws}" if split_redraws else ""
        report.append(f"{name}: test files frozen, manifest updated ({entry['build_seconds']} s{redrawn})")
    return report


def _refresh_training_cache(name: str, workers: int, directory: Path, progress: bool) -> str:
    """Regenerate the training splits of a frozen system into the cache and say whether
    they match the manifest's hashes (a mismatch is the machine's rounding, see ``build``)."""
    start = time.perf_counter()
    verdicts = []
    for split in TRAINING_SPLITS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DataHashWarning)  # the report line says it
            data = load_training_set(name, split, workers=workers, directory=directory, progress=progress)
        same = data.data_hash == data.manifest_hash
        verdicts.append(f"{split} {'matches' if same else 'differs from'} the manifest")
    seconds = time.perf_counter() - start
    return (
        f"{name}: frozen test files kept; training cache regenerated in {seconds:.0f} s, "
        f"{', '.join(verdicts)} (use --refreeze to rewrite the frozen files)"
    )


def _stamp(manifest: dict, settings: GeneratorSettings, protocol: Protocol, workers: int) -> None:
    manifest.update(
        {
            "suite_version": __version__,
            "default_protocol": protocol.name,
            "generator": {
                "dt": settings.dt,
                "transient_steps": settings.transient_steps,
                "kept_steps": settings.kept_steps,
                "sample_times": "dt * k exactly",
                "splits": {
                    k: {"seed": v.seed, "first_index": v.first_index, "size": v.size, "ranges": v.ranges}
                    for k, v in SPLITS.items()
                },
                "solvers": {n: vars(get_system(n).solver) for n in (*SYSTEM_NAMES, *manifest["systems"])},
            },
            "built_with": {
                "numpy": np.__version__,
                "scipy": scipy.__version__,
                "python": platform.python_version(),
                "workers": workers,
            },
        }
    )


def freeze_regimes(systems: list[str] | None = None, directory: Path | None = None) -> list[str]:
    """Compute the spectrum of every frozen test trajectory of ``systems`` (default: the
    paper's five) from its first kept state and write their rows into the regimes table
    beside the test files. Returns one line per system with its label counts."""
    # lazily: science.dynamics imports torch, which listing and reading data never need
    from pidm_bench.science.dynamics import SETTINGS

    directory = directory or datasets_dir()
    report = []
    for name in systems or list(SYSTEM_NAMES):
        start = time.perf_counter()
        rows: list[RegimeRow] = []
        for split in TEST_SPLITS:
            ts = load_test_set(name, split, directory=directory)
            spectrum = trial_spectra(name, ts.states[:, 0].astype(float), ts.params)
            rows += spectrum_rows(name, split, spectrum, ts.params)
        write_regimes(rows, {name: SETTINGS[name]}, directory, source="datasets regimes")
        counts = {split: dict(Counter(r.label for r in rows if r.split == split)) for split in TEST_SPLITS}
        report.append(f"{name}: regimes {counts} ({time.perf_counter() - start:.0f} s)")
    return report


def verify(directory: Path | None = None) -> list[str]:
    """Every problem with the committed files, one line each naming the file and the fix:
    the manifest's structure and hashes (every system of the suite present), each frozen
    file's sha256, and each file's own metadata against the manifest's normalisation."""
    directory = directory or datasets_dir()
    path = manifest_path(directory)
    manifest = load_manifest(directory, check=False)
    problems = [f"{path.name}: {p}; {restore_hint(path)}" for p in manifest_problems(manifest)]
    systems = manifest.get("systems") if isinstance(manifest, dict) else None
    for name, entry in systems.items() if isinstance(systems, dict) else []:
        for f in (entry.get("files") or {}).values() if isinstance(entry, dict) else []:
            if not isinstance(f, dict) or "path" not in f:
                continue
            file = directory / f["path"]
            if not file.is_file():
                problems.append(f"{f['path']}: missing; {restore_hint(file)}")
            elif sha256_file(file) != f.get("sha256"):
                problems.append(
                    f"{f['path']}: sha256 differs from the manifest (changed bytes); {restore_hint(file)}"
                )
            elif read_metadata(file).get("normalisation") != entry.get("normalisation"):
                problems.append(
                    f"{path.name}: the normalisation of {name} differs from the one frozen in {f['path']}; "
                    f"{restore_hint(path)}"
                )
    if isinstance(manifest, dict) and "regimes" in manifest:
        try:
            load_regimes(directory)
        except DatasetError as exc:
            problems.append(str(exc))
    return problems


def info(directory: Path | None = None) -> list[dict]:
    """One row per system and split: size, the tail heuristic's regime counts (``tail_*``),
    the spectrum's from the regimes table where it has the system, redraws, file and hash."""
    # lazily: science.dynamics imports torch, which listing and reading data never need
    from pidm_bench.science.dynamics import REGIMES

    manifest = load_manifest(directory)
    try:
        spectral = Counter((k[0], k[1], r.label) for k, r in load_regimes(directory).items())
    except DatasetError:
        spectral = Counter()
    rows = []
    for name, entry in manifest["systems"].items():
        for split, s in entry["splits"].items():
            f = entry["files"].get(split, {})
            rows.append(
                {
                    "system": name,
                    "split": split,
                    "size": s["size"],
                    "seed": s["seed"],
                    **{f"tail_{r}": s["regimes"].get(r, 0) for r in ("chaotic", "periodic", "fixed_point")},
                    **(
                        {f"spectrum_{r}": spectral[(name, split, r)] for r in REGIMES}
                        if split in TEST_SPLITS
                        else {f"spectrum_{r}": "" for r in REGIMES}
                    ),
                    "redraws": sum(s["redraws"].values()),
                    "split_redraws": s.get("split_redraws", ""),
                    "file": f.get("path", "(regenerated cache)"),
                    "hash": (f.get("sha256") or s["hash"])[:12],
                }
            )
    return rows


def protocol_hashes(systems: list[str] | None = None) -> dict[str, str]:
    """``system/split/protocol`` -> the observation hash of every derived test set of the
    sweep grids (``pidm_bench.data.protocols.GRIDS``), drawn from the frozen truth."""
    return {
        f"{system}/{split}/{protocol}": load_test_set(system, split, protocol).sha256
        for system in systems or list(SYSTEM_NAMES)
        for split in TEST_SPLITS
        for protocol in GRIDS["all"]
        if protocol != DEFAULT_PROTOCOL
    }


def freeze_protocols(directory: Path | None = None) -> Path:
    """Write ``protocols.json`` beside the manifest: the committed hash of every derived test
    set, against which each later derivation is checked."""
    path = (directory or datasets_dir()) / PROTOCOL_HASHES
    path.write_text(json.dumps(protocol_hashes(), indent=1, sort_keys=True) + "\n")
    return path


def verify_protocols(directory: Path | None = None) -> list[str]:
    """One line per derived test set whose observations differ from ``protocols.json``."""
    path = (directory or datasets_dir()) / PROTOCOL_HASHES
    if not path.is_file():
        return [f"{path}: missing; write it with 'pidm-bench datasets freeze-protocols'"]
    expected = json.loads(path.read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the lines below say it
        found = protocol_hashes()
    return [
        f"{key}: derived observations {found.get(key, 'missing')[:12]} differ from the committed "
        f"{digest[:12]} (another numpy or CPU rounding the draws differently?)"
        for key, digest in expected.items()
        if found.get(key) != digest
    ]

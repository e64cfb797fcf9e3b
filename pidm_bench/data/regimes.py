"""The regime of every frozen test trajectory from its Lyapunov spectrum: the frozen, hashed
regimes table beside the test files (``regimes.csv``) and :func:`regime_of`, the one regime
label the verdict, the tables and the dynamics cards read.

Each row is one test trajectory (system, split, trial): the label that
:func:`pidm_bench.science.dynamics.regime` gives its spectrum, the positive count, the
Kaplan-Yorke dimension, the exponents and their standard errors, the exponent sum beside
the time-averaged divergence of the vector field (they agree for a bounded orbit), the
finite-time MLE over a window's span and the escape time. The spectrum starts from the
trajectory's first kept state with its own parameters, under the system's
:data:`~pidm_bench.science.dynamics.SETTINGS`, as the dynamics card's per-trial spectrum
does (the card reads these rows when the settings agree). The data's own ``regime`` column
is the tail heuristic (:func:`pidm_bench.data.generate.classify_regime`), kept in the frozen
bytes and read as ``tail_regime``.

The manifest's ``regimes`` entry holds the table's sha256 and the settings of each
system's rows; :func:`load_regimes` checks both.
"""

from __future__ import annotations

import csv
import io
from dataclasses import asdict, dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pidm_bench.core.errors import DatasetError
from pidm_bench.data.generate import DT, KEPT_STEPS
from pidm_bench.data.manifest import load_manifest, manifest_to_update, save_manifest
from pidm_bench.data.paths import datasets_dir, restore_hint
from pidm_bench.data.store import sha256_file
from pidm_bench.systems import ALL_SYSTEM_NAMES, get_system

if TYPE_CHECKING:
    from pidm_bench.science.dynamics import Spectrum, SpectrumSettings

REGIMES_NAME = "regimes.csv"
# the time span of a test window (L = 1000 samples of dt = 0.05): the window MLE's span
WINDOW = KEPT_STEPS * DT
MAX_DIM = 20  # the widest system (Lorenz-96): lambda_1 .. lambda_20 columns
COLUMNS = (
    "system",
    "split",
    "trial",
    "label",
    "n_positive",
    "kaplan_yorke",
    "exponent_sum",
    "divergence",
    "window_mle",
    "escape_time",
    *(f"lambda_{i}" for i in range(1, MAX_DIM + 1)),
    *(f"stderr_{i}" for i in range(1, MAX_DIM + 1)),
)


@dataclass(frozen=True)
class RegimeRow:
    """One test trajectory's spectrum and regime (NaN where undefined: an unbounded orbit)."""

    system: str
    split: str
    trial: int
    label: str
    n_positive: int | None
    kaplan_yorke: float
    exponent_sum: float
    divergence: float
    window_mle: float
    escape_time: float
    exponents: tuple[float, ...]
    stderr: tuple[float, ...]


def trial_spectra(
    system_name: str, x0: np.ndarray, params: np.ndarray, settings: SpectrumSettings | None = None
) -> Spectrum:
    """The spectra of the orbits from ``x0`` (N, D) with ``params`` (N, P) under the system's
    settings (the amplitude bound, a window's span for the window MLE)."""
    # imported here, as below: a reader of the table (the verdict's regime_of) needs no torch
    from pidm_bench.science.dynamics import SETTINGS, lyapunov_spectrum

    system = get_system(system_name)
    return lyapunov_spectrum(
        system.vector_field,
        x0,
        params,
        settings or SETTINGS[system_name],
        bound=system.amplitude_bound,
        window=WINDOW,
    )


def spectrum_rows(system_name: str, split: str, spectrum: Spectrum, params: np.ndarray) -> list[RegimeRow]:
    """The table rows of a split's trials from their spectra (trial i is row i)."""
    from pidm_bench.science.dynamics import kaplan_yorke_dimension, mean_divergence, positive_count, regime

    system = get_system(system_name)
    divergence = mean_divergence(system.vector_field, spectrum.orbit, params)
    rows = []
    for i, (lam, se) in enumerate(zip(spectrum.exponents, spectrum.stderr, strict=True)):
        label = regime(lam, se, spectrum.tolerance)
        bounded = label != "unbounded"
        rows.append(
            RegimeRow(
                system=system_name,
                split=split,
                trial=i,
                label=label,
                n_positive=positive_count(lam, se, spectrum.tolerance) if bounded else None,
                kaplan_yorke=kaplan_yorke_dimension(lam, spectrum.tolerance),
                exponent_sum=float(np.sum(lam)),
                divergence=float(divergence[i]) if bounded else float("nan"),
                window_mle=float(spectrum.window_mle[i]),
                escape_time=float(spectrum.escape_time[i]),
                exponents=tuple(float(v) for v in lam),
                stderr=tuple(float(v) for v in se),
            )
        )
    return rows


def _text(value: float | int | None) -> str:
    """A cell: ``repr`` of a float (exact round trip), empty for None or NaN."""
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return ""
    return repr(float(value)) if isinstance(value, float) else str(value)


def _float(cell: str) -> float:
    return float(cell) if cell else float("nan")


def _order(row: RegimeRow) -> tuple[int, int, int]:
    return (ALL_SYSTEM_NAMES.index(row.system), ("id", "ood").index(row.split), row.trial)


def table_text(rows: list[RegimeRow]) -> str:
    """The CSV text of ``rows``, sorted by system (the suite's order), split and trial."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(COLUMNS)
    for r in sorted(rows, key=_order):
        pad = [""] * (MAX_DIM - len(r.exponents))
        writer.writerow(
            [r.system, r.split, r.trial, r.label, _text(r.n_positive)]
            + [_text(v) for v in (r.kaplan_yorke, r.exponent_sum, r.divergence, r.window_mle, r.escape_time)]
            + [_text(v) for v in r.exponents]
            + pad
            + [_text(v) for v in r.stderr]
            + pad
        )
    return out.getvalue()


def parse_table(text: str) -> list[RegimeRow]:
    """The rows of a regimes table's CSV text."""
    reader = csv.DictReader(io.StringIO(text))
    if tuple(reader.fieldnames or ()) != COLUMNS:
        raise DatasetError(f"{REGIMES_NAME}: its columns are not the regimes table's")
    rows = []
    for c in reader:
        dim = get_system(c["system"]).state_dim
        rows.append(
            RegimeRow(
                system=c["system"],
                split=c["split"],
                trial=int(c["trial"]),
                label=c["label"],
                n_positive=int(c["n_positive"]) if c["n_positive"] else None,
                kaplan_yorke=_float(c["kaplan_yorke"]),
                exponent_sum=_float(c["exponent_sum"]),
                divergence=_float(c["divergence"]),
                window_mle=_float(c["window_mle"]),
                escape_time=_float(c["escape_time"]),
                exponents=tuple(_float(c[f"lambda_{i}"]) for i in range(1, dim + 1)),
                stderr=tuple(_float(c[f"stderr_{i}"]) for i in range(1, dim + 1)),
            )
        )
    return rows


def write_regimes(
    rows: list[RegimeRow],
    settings: dict[str, SpectrumSettings],
    directory: Path | None = None,
    source: str = "computed by the data build",
) -> Path:
    """Put ``rows`` into the regimes table of ``directory`` (replacing the rows of their
    systems, keeping the others) and record its sha256 and each system's settings and
    ``source`` (where its spectra were integrated) in the manifest's ``regimes`` entry."""
    directory = directory or datasets_dir()
    path = directory / REGIMES_NAME
    systems = {r.system for r in rows}
    kept = [r for r in parse_table(path.read_text()) if r.system not in systems] if path.is_file() else []
    path.write_text(table_text(kept + rows))
    manifest = manifest_to_update(directory)
    entry = manifest.get("regimes", {})
    entry["path"] = REGIMES_NAME
    entry["sha256"] = sha256_file(path)
    for key, value in (("settings", lambda s: asdict(settings[s])), ("sources", lambda s: source)):
        merged = {**entry.get(key, {}), **{s: value(s) for s in systems}}
        entry[key] = {s: merged[s] for s in ALL_SYSTEM_NAMES if s in merged}
    manifest["regimes"] = entry
    save_manifest(manifest, directory)
    _table.cache_clear()
    return path


@cache
def _table(directory: Path, sha256: str) -> dict[tuple[str, str, int], RegimeRow]:
    path = directory / REGIMES_NAME
    if not path.is_file():
        raise DatasetError(f"{path}: missing; {restore_hint(path)}")
    if sha256_file(path) != sha256:
        raise DatasetError(f"{path}: sha256 differs from the manifest (changed bytes); {restore_hint(path)}")
    return {(r.system, r.split, r.trial): r for r in parse_table(path.read_text())}


def regimes_entry(directory: Path | None = None) -> dict:
    """The manifest's ``regimes`` entry (path, sha256, settings per system)."""
    directory = directory or datasets_dir()
    entry = load_manifest(directory).get("regimes")
    if not isinstance(entry, dict) or "sha256" not in entry:
        raise DatasetError(
            f"the manifest in {directory} has no regimes table; write it with 'pidm-bench datasets regimes'"
        )
    return entry


def load_regimes(directory: Path | None = None) -> dict[tuple[str, str, int], RegimeRow]:
    """Every row of the regimes table by (system, split, trial), its sha256 checked."""
    directory = (directory or datasets_dir()).resolve()
    return _table(directory, regimes_entry(directory)["sha256"])


def regime_of(system: str, split: str, trial: int, directory: Path | None = None) -> str:
    """The regime of test trajectory ``trial`` of ``system``'s ``split`` by its Lyapunov
    spectrum: hyperchaotic, chaotic, periodic, fixed_point or unbounded."""
    try:
        return load_regimes(directory)[(system, split, int(trial))].label
    except KeyError:
        raise DatasetError(
            f"the regimes table has no row for {system} {split} trial {trial}; "
            f"write it with 'pidm-bench datasets regimes --system {system}'"
        ) from None


def rows_for(
    system: str, directory: Path | None = None, settings: SpectrumSettings | None = None
) -> list[RegimeRow] | None:
    """The table's rows of ``system`` in (split, trial) order, or None where the table lacks
    it or holds it under other settings than ``settings`` (default: the system's)."""
    from pidm_bench.science.dynamics import SETTINGS

    directory = directory or datasets_dir()
    try:
        entry = regimes_entry(directory)
        table = load_regimes(directory)
    except DatasetError:
        return None
    wanted = asdict(settings or SETTINGS[system])
    if entry["settings"].get(system) != wanted:
        return None
    rows = [r for key, r in table.items() if key[0] == system]
    return sorted(rows, key=_order) or None

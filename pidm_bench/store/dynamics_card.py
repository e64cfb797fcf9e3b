"""The dynamics card of a system, typed: the model of ``<out>/dynamics/<system>.json``, its
reader and writer, and its assembly from the system's test sets.

A card holds the run's settings, the spectrum at the canonical parameters (the mean over
:data:`CANONICAL_STARTS` starts on the attractor), the published values where there are
some, and per test split the spectrum, regime and stiffness of every trial beside the
data's heuristic label. The science (spectra, regimes, stiffness) is
:mod:`pidm_bench.science.dynamics`; the Markdown card is :mod:`pidm_bench.render.dynamics`.

Every reader goes through :func:`load_card`: a file that is not a card as
:func:`system_card` makes it stops with one line naming the file and how to rewrite it.
:meth:`DynamicsCard.to_json` gives the file's text; ``to_json(load_card(path))`` is the
file as written.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_serializer

from pidm_bench.core.errors import BenchError
from pidm_bench.data.api import load_test_set
from pidm_bench.data.generate import DT, TRANSIENT_STEPS
from pidm_bench.data.regimes import WINDOW, RegimeRow, regimes_entry, rows_for, spectrum_rows, trial_spectra
from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.data.store import TestSet
from pidm_bench.science.dynamics import (
    LITERATURE,
    REGIMES,
    SETTINGS,
    Spectrum,
    SpectrumSettings,
    heuristic_class,
    kaplan_yorke_dimension,
    lyapunov_spectrum,
    mean_divergence,
    positive_count,
    regime,
    step_error,
    stiffness,
)
from pidm_bench.science.integrators import dp5_step
from pidm_bench.systems import System, get_system

METHOD = "QR (Benettin) on DP5 tangent dynamics, Jacobian by torch autograd"
CANONICAL_STARTS = 16
# the system notes a card carries (the analytic divergence where there is one, the time unit)
CARD_NOTES = ("divergence", "time")
CANONICAL_SEED = 0

Regime = Literal["hyperchaotic", "chaotic", "periodic", "fixed_point", "unbounded"]
Number = float | None  # NaN is written as null


class CardError(BenchError):
    """A dynamics card file that is missing, not JSON or not laid out as a card."""


class _Entry(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _Optional(_Entry):
    """An entry whose optional fields (:attr:`OPTIONAL`, added after the first cards were
    written) are left out of the file when unset, so a card written before them reads back
    byte for byte."""

    OPTIONAL: ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _no_null_optionals(self, handler: Any) -> dict[str, Any]:
        data = handler(self)
        for key in self.OPTIONAL:
            if data.get(key) is None:
                data.pop(key, None)
        return data


class StiffnessEntry(_Entry):
    """:class:`pidm_bench.science.dynamics.Stiffness` of a set of states."""

    ratio_median: float
    ratio_max: float
    radius_median: float
    radius_max: float


class SettingsEntry(_Entry):
    """The :class:`SpectrumSettings` of the run and the zero tolerance they give."""

    h: float
    transient: float
    duration: float
    qr_every: int
    blocks: int
    zero_tolerance: float


class LiteratureEntry(_Optional):
    """A published spectrum (null where an exponent is not given), its source, and where
    given its number of positive exponents and a note."""

    OPTIONAL: ClassVar[tuple[str, ...]] = ("n_positive", "note")
    exponents: list[Number]
    kaplan_yorke: Number
    source: str
    n_positive: int | None = None
    note: str | None = None


class AccuracyEntry(_Entry):
    """How accurately the spectrum's orbits are integrated beside the data's solver: the
    relative local error of one DP5 step of ``h`` (median and maximum over the canonical
    orbits' states, :func:`pidm_bench.science.dynamics.step_error`) and the data solver's
    settings (its ``rtol`` bounds the data's local error per step)."""

    step_error_median: float
    step_error_max: float
    data_solver: str
    data_rtol: float
    data_atol: float


class CanonicalEntry(_Optional):
    """The canonical parameters: the mean spectrum over the bounded starts (``stderr``
    across starts) with its positive count, Kaplan-Yorke dimension and label, each start's
    label and exponents, the stiffness along the bounded starts' orbits (absent from the
    file when no start stayed bounded) and the time-averaged divergence of the vector field
    along them, which the exponents sum to."""

    OPTIONAL: ClassVar[tuple[str, ...]] = ("stiffness", "divergence")

    params: dict[str, float]
    exponents: list[Number]
    stderr: list[Number]
    n_positive: int | None
    kaplan_yorke: Number
    label: Regime
    starts: int
    start_labels: list[Regime]
    start_exponents: list[list[Number]]
    stiffness: StiffnessEntry | None = None
    divergence: Number = None


class TrialEntry(_Optional):
    """One test trajectory: its parameters, its spectrum from the first kept state (with
    positive count, Kaplan-Yorke dimension and label), the data's tail-heuristic label
    (``heuristic_label``, the frozen files' ``regime`` column), the finite-time MLE over a
    window's span, when it left the bound (null: never), the stiffness along the stored
    window and the time-averaged divergence along the spectrum's orbit."""

    OPTIONAL: ClassVar[tuple[str, ...]] = ("divergence",)

    trial: int
    params: dict[str, Number]
    exponents: list[Number]
    stderr: list[Number]
    n_positive: int | None
    kaplan_yorke: Number
    label: Regime
    heuristic_label: str
    window_mle: Number
    escape_time: Number
    stiffness: StiffnessEntry
    divergence: Number = None


class SplitEntry(_Entry):
    """One test split: the test file's hash and protocol, the count of each regime, the
    heuristic labels' counts, their cross-tabulation (heuristic -> spectrum label -> count),
    the fraction of trials where they agree, and the trials."""

    sha256: str
    protocol: str
    label_counts: dict[Regime, int]
    heuristic_counts: dict[str, int]
    confusion: dict[str, dict[Regime, int]]
    agreement: float
    trials: list[TrialEntry]

    @field_validator("label_counts")
    @classmethod
    def _every_regime(cls, counts: dict[str, int]) -> dict[str, int]:
        if list(counts) != list(REGIMES):
            raise ValueError(f"needs a count for each of {', '.join(REGIMES)} in that order")
        return counts


class DynamicsCard(_Optional):
    """The whole card, as ``<out>/dynamics/<system>.json`` holds it (``labels``: split ->
    trial number as text -> the trial's spectrum label; ``regimes_sha256``: the regimes
    table the trials' spectra were read from, absent where they were computed here)."""

    OPTIONAL: ClassVar[tuple[str, ...]] = ("accuracy", "regimes_sha256", "notes")

    system: str
    title: str
    state_dim: int
    method: str
    settings: SettingsEntry
    canonical: CanonicalEntry
    literature: LiteratureEntry | None
    splits: dict[str, SplitEntry]
    labels: dict[str, dict[str, Regime]]
    elapsed_s: float
    accuracy: AccuracyEntry | None = None
    regimes_sha256: str | None = None
    notes: dict[str, str] | None = None

    @field_validator("splits", "labels")
    @classmethod
    def _every_split(cls, value: dict[str, Any]) -> dict[str, Any]:
        if list(value) != list(TEST_SPLITS):
            raise ValueError(f"needs the test splits {', '.join(TEST_SPLITS)} in that order")
        return value

    def to_json(self) -> str:
        """The card file's text."""
        return json.dumps(self.model_dump(), indent=1, allow_nan=False) + "\n"


def card_path(out_dir: Path, system: str) -> Path:
    """Where a system's card is written under an output folder."""
    return Path(out_dir) / "dynamics" / f"{system}.json"


def parse_card(text: str, source: Path | str) -> DynamicsCard:
    """The card in ``text`` (read from ``source``, named in the error), or :class:`CardError`
    on one line: what is wrong where, and the command that rewrites the card."""
    path = Path(source)
    fix = (
        f"rewrite it with 'pidm-bench dynamics --system {path.stem} --out {path.parent.parent}' or delete it"
    )
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CardError(f"{path}: not JSON ({exc}); {fix}") from None
    try:
        return DynamicsCard.model_validate(data, strict=True)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "card"
        more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        msg = " ".join(str(first["msg"]).split())
        raise CardError(f"{path}: not a dynamics card: {where}: {msg}{more}; {fix}") from None


def load_card(path: Path) -> DynamicsCard:
    """The card file at ``path``, validated (:func:`parse_card`)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CardError(f"{path}: cannot read the dynamics card ({exc.strerror})") from None
    return parse_card(text, path)


def load_cards(out_dir: Path) -> dict[str, DynamicsCard]:
    """The cards written under ``out_dir`` (``dynamics/<system>.json``), by system."""
    folder = Path(out_dir) / "dynamics"
    return {p.stem: load_card(p) for p in sorted(folder.glob("*.json"))} if folder.is_dir() else {}


def _number(value: float) -> float | None:
    """A float for JSON: NaN becomes null."""
    return None if not np.isfinite(value) else float(value)


def _numbers(values: np.ndarray) -> list[float | None]:
    return [_number(v) for v in values]


def describe(exponents: np.ndarray, stderr: np.ndarray, tolerance: float) -> dict[str, Any]:
    """The card's fields of one spectrum: exponents, standard errors, positive count,
    Kaplan-Yorke dimension and regime label."""
    label = regime(exponents, stderr, tolerance)
    return {
        "exponents": _numbers(exponents),
        "stderr": _numbers(stderr),
        "n_positive": None if label == "unbounded" else positive_count(exponents, stderr, tolerance),
        "kaplan_yorke": _number(kaplan_yorke_dimension(exponents, tolerance)),
        "label": label,
    }


def canonical_starts(system: System, settings: SpectrumSettings) -> np.ndarray:
    """:data:`CANONICAL_STARTS` initial states drawn uniformly from the system's initial box
    (seed :data:`CANONICAL_SEED`), each advanced at the canonical parameters for the data's
    own transient (700 steps of 0.05) so that they start on the attractor as a test window
    does. Random rather than the box's centre: that can be an invariant set (the z-axis of
    Lorenz-63, the origin of Hyper5D)."""
    box = np.asarray(system.initial_box, dtype=float)
    x = np.random.default_rng(CANONICAL_SEED).uniform(box[:, 0], box[:, 1], size=(CANONICAL_STARTS, len(box)))
    p = np.asarray(system.canonical_params, dtype=float)
    for _ in range(round(TRANSIENT_STEPS * DT / settings.h)):
        x = dp5_step(system.vector_field, x, p, settings.h)
    return x


def _stiffness(system: System, states: np.ndarray, params: np.ndarray) -> StiffnessEntry:
    return StiffnessEntry(**asdict(stiffness(system.vector_field, states, params)))


def _canonical_entry(system: System, spectrum: Spectrum) -> CanonicalEntry:
    """The canonical-parameter section: the mean spectrum over the bounded starts (standard
    error across starts), each start's own label, the stiffness along all their orbits and
    the time-averaged divergence along them."""
    bounded = ~np.isnan(spectrum.exponents).any(axis=1)
    lam = spectrum.exponents[bounded]
    mean = lam.mean(axis=0) if len(lam) else np.full(system.state_dim, np.nan)
    spread = lam.std(axis=0, ddof=1) / np.sqrt(len(lam)) if len(lam) > 1 else np.full_like(mean, np.nan)
    pooled = spectrum.orbit[bounded].reshape(-1, system.state_dim)
    params = np.tile(system.canonical_params, (int(bounded.sum()), 1))
    divergence = mean_divergence(system.vector_field, spectrum.orbit[bounded], params) if len(lam) else []
    return CanonicalEntry(
        params=dict(zip(system.param_names, system.canonical_params, strict=True)),
        **describe(mean, spread, spectrum.tolerance),
        starts=int(bounded.sum()),
        start_labels=spectrum.regimes(),
        start_exponents=[_numbers(e) for e in spectrum.exponents],
        stiffness=_stiffness(system, pooled, system.canonical_params) if len(pooled) else None,
        divergence=_number(float(np.mean(divergence))) if len(lam) else None,
    )


def _accuracy(system: System, spectrum: Spectrum, h: float) -> AccuracyEntry | None:
    """The DP5 step's local error along the canonical orbits (every 10th state) beside the
    data solver's settings."""
    bounded = ~np.isnan(spectrum.exponents).any(axis=1)
    if not bounded.any():
        return None
    states = spectrum.orbit[bounded][:, ::10].reshape(-1, system.state_dim)
    error = step_error(system.vector_field, states, np.asarray(system.canonical_params), h)
    solver = system.solver
    return AccuracyEntry(
        step_error_median=float(np.median(error)),
        step_error_max=float(np.max(error)),
        data_solver=f"{solver.method} (max_step {solver.max_step:g})",
        data_rtol=solver.rtol,
        data_atol=solver.atol,
    )


def _split_entry(system: System, test_set: TestSet, rows: list[RegimeRow], tolerance: float) -> SplitEntry:
    """One test split: per-trial results (the stiffness along the stored window), label
    counts beside the data's tail-heuristic labels, their cross-tabulation and agreement."""
    trials = [
        TrialEntry(
            trial=i,
            params=dict(zip(system.param_names, _numbers(params), strict=True)),
            **describe(np.asarray(row.exponents), np.asarray(row.stderr), tolerance),
            heuristic_label=str(old),
            window_mle=_number(row.window_mle),
            escape_time=_number(row.escape_time),
            stiffness=_stiffness(system, test_set.states[i], params),
            divergence=_number(row.divergence),
        )
        for i, (params, old, row) in enumerate(zip(test_set.params, test_set.tail_regimes, rows, strict=True))
    ]
    labels = [t.label for t in trials]
    heuristic = [t.heuristic_label for t in trials]
    confusion: dict[str, Counter] = {}
    for old, new in zip(heuristic, labels, strict=True):
        confusion.setdefault(old, Counter())[new] += 1
    agree = [old == heuristic_class(new) for old, new in zip(heuristic, labels, strict=True)]
    return SplitEntry(
        sha256=test_set.sha256,
        protocol=test_set.protocol,
        label_counts={r: labels.count(r) for r in REGIMES},
        heuristic_counts=dict(Counter(heuristic)),
        confusion={old: dict(c) for old, c in confusion.items()},
        agreement=float(np.mean(agree)),
        trials=trials,
    )


def _trial_rows(
    name: str, test_sets: dict[str, TestSet], settings: SpectrumSettings
) -> tuple[dict[str, list[RegimeRow]], str | None]:
    """Each split's per-trial spectra: from the frozen regimes table where it holds the
    system under these settings (the one label everywhere; its sha256 is returned),
    otherwise computed here by the same function from each trial's first kept state."""
    table = rows_for(name, settings=settings)
    if table is not None:
        return {split: [r for r in table if r.split == split] for split in test_sets}, regimes_entry()[
            "sha256"
        ]
    rows = {}
    for split, ts in test_sets.items():
        spectrum = trial_spectra(name, ts.states[:, 0].astype(float), ts.params, settings)
        rows[split] = spectrum_rows(name, split, spectrum, ts.params)
    return rows, None


def system_card(name: str, settings: SpectrumSettings | None = None) -> DynamicsCard:
    """The dynamics card of system ``name``: the spectrum at the canonical parameters (from
    :func:`canonical_starts`) and on every test trajectory of both splits (from its first
    kept state with its own parameters; read from the regimes table where it has them)."""
    system = get_system(name)
    settings = settings or SETTINGS[name]
    started = time.perf_counter()
    test_sets = {split: load_test_set(name, split) for split in TEST_SPLITS}
    starts = canonical_starts(system, settings)
    canonical = lyapunov_spectrum(
        system.vector_field,
        starts,
        np.tile(system.canonical_params, (len(starts), 1)),
        settings,
        bound=system.amplitude_bound,
        window=WINDOW,
    )
    rows, table_sha = _trial_rows(name, test_sets, settings)
    splits = {
        split: _split_entry(system, ts, rows[split], canonical.tolerance) for split, ts in test_sets.items()
    }
    reference = LITERATURE.get(name)
    notes = {k: v for k, v in system.notes.items() if k in CARD_NOTES}
    return DynamicsCard(
        system=name,
        title=system.title,
        state_dim=system.state_dim,
        method=METHOD,
        settings=SettingsEntry(**asdict(settings), zero_tolerance=canonical.tolerance),
        canonical=_canonical_entry(system, canonical),
        literature=LiteratureEntry(**asdict(reference)) if reference else None,
        splits=splits,
        labels={split: {str(t.trial): t.label for t in s.trials} for split, s in splits.items()},
        elapsed_s=time.perf_counter() - started,
        accuracy=_accuracy(system, canonical, settings.h),
        regimes_sha256=table_sha,
        notes=notes or None,
    )

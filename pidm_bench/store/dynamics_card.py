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
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_serializer

from pidm_bench.core.errors import BenchError
from pidm_bench.data.api import load_test_set
from pidm_bench.data.generate import DT, KEPT_STEPS, TRANSIENT_STEPS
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
    positive_count,
    regime,
    stiffness,
)
from pidm_bench.science.integrators import dp5_step
from pidm_bench.systems import System, get_system

METHOD = "QR (Benettin) on DP5 tangent dynamics, Jacobian by torch autograd"
# The time span of a test window (L = 1000 samples of dt = 0.05): the window MLE's span.
WINDOW = KEPT_STEPS * DT
CANONICAL_STARTS = 16
CANONICAL_SEED = 0

Regime = Literal["hyperchaotic", "chaotic", "periodic", "fixed_point", "unbounded"]
Number = float | None  # NaN is written as null


class CardError(BenchError):
    """A dynamics card file that is missing, not JSON or not laid out as a card."""


class _Entry(BaseModel):
    model_config = ConfigDict(extra="forbid")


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


class LiteratureEntry(_Entry):
    """A published spectrum (null where an exponent is not given) and its source."""

    exponents: list[Number]
    kaplan_yorke: Number
    source: str


class CanonicalEntry(_Entry):
    """The canonical parameters: the mean spectrum over the bounded starts (``stderr``
    across starts) with its positive count, Kaplan-Yorke dimension and label, each start's
    label and exponents, and the stiffness along the bounded starts' orbits (absent from the
    file when no start stayed bounded)."""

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

    @model_serializer(mode="wrap")
    def _no_null_stiffness(self, handler: Any) -> dict[str, Any]:
        data = handler(self)
        if data.get("stiffness") is None:
            data.pop("stiffness", None)
        return data


class TrialEntry(_Entry):
    """One test trajectory: its parameters, its spectrum from the first kept state (with
    positive count, Kaplan-Yorke dimension and label), the data's heuristic label, the
    finite-time MLE over a window's span, when it left the bound (null: never), and the
    stiffness along the stored window."""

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


class DynamicsCard(_Entry):
    """The whole card, as ``<out>/dynamics/<system>.json`` holds it (``labels``: split ->
    trial number as text -> the trial's spectrum label)."""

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
    error across starts), each start's own label, and the stiffness along all their orbits."""
    bounded = ~np.isnan(spectrum.exponents).any(axis=1)
    lam = spectrum.exponents[bounded]
    mean = lam.mean(axis=0) if len(lam) else np.full(system.state_dim, np.nan)
    spread = lam.std(axis=0, ddof=1) / np.sqrt(len(lam)) if len(lam) > 1 else np.full_like(mean, np.nan)
    pooled = spectrum.orbit[bounded].reshape(-1, system.state_dim)
    return CanonicalEntry(
        params=dict(zip(system.param_names, system.canonical_params, strict=True)),
        **describe(mean, spread, spectrum.tolerance),
        starts=int(bounded.sum()),
        start_labels=spectrum.regimes(),
        start_exponents=[_numbers(e) for e in spectrum.exponents],
        stiffness=_stiffness(system, pooled, system.canonical_params) if len(pooled) else None,
    )


def _split_entry(system: System, test_set: TestSet, spectrum: Spectrum) -> SplitEntry:
    """One test split: per-trial results (the stiffness along the stored window), label
    counts beside the data's heuristic labels, their cross-tabulation and agreement."""
    trials = [
        TrialEntry(
            trial=i,
            params=dict(zip(system.param_names, _numbers(params), strict=True)),
            **describe(spectrum.exponents[i], spectrum.stderr[i], spectrum.tolerance),
            heuristic_label=str(old),
            window_mle=_number(spectrum.window_mle[i]),
            escape_time=_number(spectrum.escape_time[i]),
            stiffness=_stiffness(system, test_set.states[i], params),
        )
        for i, (params, old) in enumerate(zip(test_set.params, test_set.regimes, strict=True))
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


def system_card(name: str, settings: SpectrumSettings | None = None) -> DynamicsCard:
    """The dynamics card of system ``name``: the spectrum at the canonical parameters (from
    :func:`canonical_starts`) and on every test trajectory of both splits (from its first
    kept state with its own parameters), integrated as one batch."""
    system = get_system(name)
    settings = settings or SETTINGS[name]
    started = time.perf_counter()
    test_sets = {split: load_test_set(name, split) for split in TEST_SPLITS}
    starts = canonical_starts(system, settings)
    x0 = np.concatenate([starts] + [ts.states[:, 0] for ts in test_sets.values()])
    params = np.concatenate(
        [np.tile(system.canonical_params, (len(starts), 1))] + [ts.params for ts in test_sets.values()]
    )
    spectrum = lyapunov_spectrum(
        system.vector_field, x0, params, settings, bound=system.amplitude_bound, window=WINDOW
    )
    bounds = np.cumsum([0, len(starts)] + [len(ts) for ts in test_sets.values()])
    parts = [spectrum.subset(slice(lo, hi)) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
    splits = {
        split: _split_entry(system, ts, part)
        for (split, ts), part in zip(test_sets.items(), parts[1:], strict=True)
    }
    reference = LITERATURE.get(name)
    return DynamicsCard(
        system=name,
        title=system.title,
        state_dim=system.state_dim,
        method=METHOD,
        settings=SettingsEntry(**asdict(settings), zero_tolerance=spectrum.tolerance),
        canonical=_canonical_entry(system, parts[0]),
        literature=LiteratureEntry(**asdict(reference)) if reference else None,
        splits=splits,
        labels={split: {str(t.trial): t.label for t in s.trials} for split, s in splits.items()},
        elapsed_s=time.perf_counter() - started,
    )

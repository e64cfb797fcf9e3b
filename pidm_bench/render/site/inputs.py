"""What the site is drawn from, read once: the records and their statistics, the ablation's
records, the dynamics cards, the tuning studies and the saved reconstructions.

Everything about a method comes from its records (capabilities, provenance, timing) and
files beside them: the site knows no method by name. The dynamics cards are read through
their typed model (:mod:`pidm_bench.store.dynamics_card`); the tuning studies, whose
layout other parts of the suite still change, by one small function that takes what is
there.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.render.formats import fmt
from pidm_bench.render.leaderboard import _method_label
from pidm_bench.render.probabilistic import sweep_frame
from pidm_bench.science.statistics import summarise
from pidm_bench.store.dynamics_card import card_path, load_card
from pidm_bench.store.reconstructions import read_reconstructions, reconstructions_dir
from pidm_bench.store.results import SCORE, Records, latest, load_records, records_frame, results_file
from pidm_bench.systems import SYSTEM_NAMES, get_system

_ABLATION = re.compile(r"^(?P<method>.+)@lambda=(?P<value>[-+0-9.eE]+)$")


@dataclass
class SiteInputs:
    """The records of one profile and suite (``records``, of the systems ``suite``), their
    latest attempt per trial (``frame``), their per-condition statistics against
    ``reference`` (``stats``), the ablation's latest records (``ablation``), the
    leaderboard's notes, and where the site is written; the probabilistic sweep's latest
    records (``samples``)."""

    results_dir: Path
    profile: str
    out_dir: Path
    reference: str
    records: Records
    stats: pd.DataFrame
    notes: list[str]
    # the systems of the suite these records are of (the paper's five, or the premise three)
    suite: tuple[str, ...] = SYSTEM_NAMES
    frame: pd.DataFrame = field(init=False)
    ablation: pd.DataFrame = field(init=False)

    def __post_init__(self) -> None:
        self.frame = latest(records_frame(self.records))
        folder = self.results_dir / "ablation"
        self.ablation = (
            latest(records_frame(load_records(folder, self.profile))) if folder.is_dir() else pd.DataFrame()
        )

    @cached_property
    def samples(self) -> pd.DataFrame:
        """The probabilistic sweep's latest records (empty where it was not run), read only
        where the verdict is drawn."""
        return sweep_frame(self.results_dir, self.profile)

    @cached_property
    def labels(self) -> dict[str, str]:
        """Each method's label as the leaderboard shows it (with its oracle and dirty marks)."""
        if self.stats.empty:
            return {}
        marks = self.stats.groupby("method").agg(oracle=("oracle", "any"), dirty=("dirty", "sum"))
        return {m: _method_label(m, bool(r.oracle), bool(r.dirty)) for m, r in marks.iterrows()}

    @cached_property
    def method_data(self) -> dict[str, dict[str, str]]:
        """What the page's filters read of each method (``data-*`` of its rows): whether it is
        an oracle, and whether it learns a model (its records report trainable parameters)."""
        if self.stats.empty:
            return {}
        oracle = self.stats.groupby("method")["oracle"].any()
        sizes = self.frame.get("t.parameters", pd.Series(np.nan, index=self.frame.index))
        learned = (sizes.fillna(0).astype(float) > 0).groupby(self.frame.method).any()
        return {
            m: {"oracle": str(int(bool(oracle[m]))), "learned": str(int(bool(learned.get(m, False))))}
            for m in oracle.index
        }

    @cached_property
    def mean_ranks(self) -> pd.Series:
        """Each method's mean rank over the conditions it ran, best first."""
        if self.stats.empty:
            return pd.Series(dtype=float)
        return self.stats.groupby("method")["rank"].mean().sort_values(kind="stable")

    @property
    def methods(self) -> list[str]:
        """Every method with results, best mean rank first."""
        return list(self.mean_ranks.index)

    @property
    def systems(self) -> list[str]:
        """The systems with results, in the suite's order."""
        present = set(self.stats.system) if not self.stats.empty else set()
        return [s for s in self.suite if s in present]

    def splits(self, system: str) -> list[str]:
        present = set(self.stats[self.stats.system == system].split)
        return [s for s in TEST_SPLITS if s in present]

    def condition(self, system: str, split: str) -> pd.DataFrame:
        """The statistics of one condition, best rank first."""
        hit = self.stats[(self.stats.system == system) & (self.stats.split == split)]
        return hit.sort_values(["rank", "method"], kind="stable")

    def trials(self, system: str, split: str) -> pd.DataFrame:
        """The latest record of each trial of one condition (every method)."""
        f = self.frame
        return f[(f.system == system) & (f.split == split)]

    def method_records(self, method: str) -> list[dict[str, Any]]:
        return [r for r in self.records if r["method"] == method]

    def reconstructions(self, method: str, system: str, split: str) -> pd.DataFrame:
        """The reconstructions ``--save-reconstructions`` wrote for one method and condition
        (empty where none were saved)."""
        path = results_file(self.results_dir, self.profile, method, system, split)
        return read_reconstructions(reconstructions_dir(path))


def method_label(cell: str) -> str:
    """The method a leaderboard label names: the label without its marks (" †", " ‡")."""
    return cell.split(" ", 1)[0]


def condition_data(system: str, split: str) -> dict[str, str]:
    """The ``data-*`` the page's filters read of a condition's row or column: the system's
    title and the split as the site names them."""
    return {"system": get_system(system).title, "split": split_name(split)}


def split_name(split: str) -> str:
    """A split as the site names it: ID, OOD."""
    return split.upper()


def condition_name(system: str, split: str) -> str:
    """A condition as the site names it: 'Lorenz (3D) ID'."""
    return f"{get_system(system).title} {split_name(split)}"


def slug(name: str) -> str:
    """A method's name as a file name."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


@dataclass
class CardSummary:
    """What the site shows of a system's dynamics card: the canonical spectrum (rows of
    exponent index, ours, standard error, literature), facts (label, value), the regime
    counts per split, and the Markdown card itself."""

    spectrum: list[list[str]]
    facts: list[list[str]]
    regimes: dict[str, dict[str, int]]
    markdown: str


def read_card(out_dir: Path, system: str) -> CardSummary | None:
    """What the site shows of the dynamics card ``<out>/dynamics/<system>.json`` (read by
    :func:`~pidm_bench.store.dynamics_card.load_card`, which stops on a malformed card) and
    its Markdown ``.md``: only the Markdown when there is no JSON; None when there is
    neither."""
    json_path = card_path(out_dir, system)
    md_path = json_path.with_suffix(".md")
    if not json_path.is_file() and not md_path.is_file():
        return None
    markdown = md_path.read_text() if md_path.is_file() else ""
    if not json_path.is_file():
        return CardSummary([], [], {}, markdown)
    card = load_card(json_path)
    canonical = card.canonical
    literature = list(card.literature.exponents) if card.literature is not None else []
    exponents, stderr = canonical.exponents, canonical.stderr
    spectrum = [
        [
            f"λ{i + 1}",
            fmt(lam, 4),
            fmt(stderr[i], 4) if i < len(stderr) else "—",
            fmt(literature[i], 3) if i < len(literature) else "—",
        ]
        for i, lam in enumerate(exponents)
    ]
    stiffness = canonical.stiffness
    facts = [
        [name, fmt(value, 3)]
        for name, value in (
            ("regime at the canonical parameters", canonical.label),
            ("positive exponents", canonical.n_positive),
            ("Kaplan-Yorke dimension", canonical.kaplan_yorke),
            ("stiffness ratio (median)", stiffness.ratio_median if stiffness is not None else None),
            ("Jacobian spectral radius (max)", stiffness.radius_max if stiffness is not None else None),
        )
        if value is not None
    ]
    regimes = {split: dict(entry.label_counts) for split, entry in card.splits.items()}
    return CardSummary(spectrum, facts, regimes, markdown)


@dataclass
class TuningStudy:
    """One tuning study of a method on a system (``<results>/../tuning/<method>-<system>.json``):
    its trials' states, the best trial and its validation score."""

    system: str
    path: Path
    trials: int
    states: dict[str, int]
    finished: bool | None
    best: str
    score: float | None
    overrides: dict[str, Any] = field(default_factory=dict)


def tuning_studies(results_dir: Path, method: str) -> list[TuningStudy]:
    """The tuning studies of ``method`` beside the results folder (``leaderboard/tuning``
    beside ``leaderboard/results``), one per system that has one."""
    folder = Path(results_dir).parent / "tuning"
    studies = []
    for system in SYSTEM_NAMES:
        path = folder / f"{method}-{system}.json"
        if not path.is_file():
            continue
        study = json.loads(path.read_text())
        records = study.get("records") or []
        states: dict[str, int] = {}
        for r in records:
            states[str(r.get("state"))] = states.get(str(r.get("state")), 0) + 1
        best = study.get("best") or {}
        overrides = best.get("overrides")
        studies.append(
            TuningStudy(
                system=system,
                path=path,
                trials=len(records),
                states=states,
                finished=study.get("finished"),
                best="none within the caps"
                if not best
                else f"trial {best.get('number')}: "
                + ", ".join(f"{k} = {json.dumps(v)}" for k, v in (overrides or {}).items()),
                score=best.get("score"),
                overrides=dict(overrides or {}),
            )
        )
    return studies


@dataclass
class AblationPoint:
    """One value of an ablated setting on one system: mean RMSE with its bootstrap CI."""

    system: str
    value: float
    mean: float
    low: float
    high: float
    n: int


def ablation_curves(ablation: pd.DataFrame) -> dict[str, list[AblationPoint]]:
    """Per ablated method, the mean RMSE of every ``<method>@lambda=<value>`` label on each
    system (ID trials: what the ablation runs)."""
    curves: dict[str, list[AblationPoint]] = {}
    if ablation.empty:
        return curves
    for (label, system), g in ablation[ablation.split == "id"].groupby(["method", "system"]):
        match = _ABLATION.match(str(label))
        if not match:
            continue
        s = summarise(g[SCORE].to_numpy(dtype=float))
        point = AblationPoint(system, float(match["value"]), s.mean, s.ci_low, s.ci_high, s.n)
        curves.setdefault(match["method"], []).append(point)
    return {m: sorted(points, key=lambda p: (p.system, p.value)) for m, points in curves.items()}


def nearest_observation(mask: np.ndarray) -> np.ndarray:
    """Steps from each step to the nearest observed one (``mask`` (L,) or (L, D): a step is
    observed when any channel is); 0 at an observation."""
    observed = np.flatnonzero(mask.any(axis=-1) if mask.ndim > 1 else mask)
    steps = np.arange(mask.shape[0])
    if not len(observed):
        return np.full(len(steps), len(steps))
    right = np.searchsorted(observed, steps).clip(max=len(observed) - 1)
    left = (right - 1).clip(min=0)
    return np.minimum(np.abs(observed[right] - steps), np.abs(steps - observed[left]))

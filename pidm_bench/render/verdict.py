"""The verdict: each claim of the paper (abstract, results, conclusion), tested on our
records, one line each: holds, does not hold, or cannot tell from this suite, with the
effect size and its 95% CI and the table that shows it.

The claims are data (``pidm_bench/reference/claims.json``, read by
:mod:`pidm_bench.render.claims`): their text, where they stand in the paper, the numbers
they assert and the kind and parameters of the test that decides them. Here, one function
per kind of test gathers the evidence from the records (:data:`KINDS`), and one rule
ladder, :func:`decide`, turns any claim's evidence into its label and the reason for it.

Effect sizes are ratios of mean RMSE over the same trials (``a / b`` < 1: ``a`` is the more
accurate), with a paired BCa bootstrap CI; differences are judged by that CI and the paired
Wilcoxon test (Holm-adjusted within a claim) at the significance level
:data:`~pidm_bench.science.statistics.ALPHA`, never by a p-value alone. A published number
is matched only by a CI that contains it, never by a non-significant difference.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.render.ablation import ablation_label
from pidm_bench.render.claims import (
    AblationSuperiority,
    ClaimSpec,
    LyapunovCollapse,
    LyapunovEquivalence,
    PairedSuperiority,
    ParameterMape,
    PublishedFactor,
    Spectrum,
    Speed,
    Stiffness,
    StrongestNonOracle,
    StrongestOf,
    UpToFactor,
    load_claims,
)
from pidm_bench.science.statistics import ALPHA, holm, paired_ratio, summarise, wilcoxon_paired
from pidm_bench.store.dynamics_card import DynamicsCard
from pidm_bench.store.results import SCORE

HOLDS, FAILS, UNKNOWN = "holds", "does not hold", "cannot tell"
MISSING_EFFECT = "—"
HEADERS = ["claim of the paper", "where", "what we test", "effect (95% CI)", "verdict", "shown in"]


@dataclass
class Claim:
    """One line of the verdict, and the ladder's reason for its label (not a column)."""

    claim: str
    source: str
    test: str
    effect: str
    verdict: str
    shown_in: str
    reason: str = ""
    id: str = ""

    def row(self) -> list[str]:
        return [self.claim, self.source, self.test, self.effect, self.verdict, self.shown_in]


# --- evidence: what a test found on each of the units (conditions, points) it decides on


@dataclass(frozen=True)
class Contrast:
    """A claimed difference: the ratio ``a / b`` with its CI and p-value (Holm-adjusted
    within the claim; ``None``: judged by the CI alone), claimed below 1 (``lower``) or
    above."""

    label: str
    ratio: float
    low: float
    high: float
    p: float | None
    expect: Literal["lower", "higher"]


@dataclass(frozen=True)
class Band:
    """A claimed match: a ratio with its CI, claimed within 1 +- ``margin``."""

    label: str
    ratio: float
    low: float
    high: float
    margin: float


@dataclass(frozen=True)
class Bound:
    """A claimed bound: a value (with its CI where it has one; else ``low`` = ``high`` =
    ``value``) ``below`` / ``at_most`` / ``at_least`` ``limit``. Where the bound cannot be
    measured as the paper meant it (other hardware), ``refutes`` is False: a value on the
    wrong side leaves it undecided."""

    label: str
    value: float
    low: float
    high: float
    limit: float
    side: Literal["below", "at_most", "at_least"]
    refutes: bool = True

    @classmethod
    def point(cls, label: str, value: float, limit: float, side: str, refutes: bool = True) -> Bound:
        return cls(label, value, value, value, limit, side, refutes)  # type: ignore[arg-type]


Unit = Contrast | Band | Bound


@dataclass(frozen=True)
class Contains:
    """A published number that the CI ``[low, high]`` of ``label`` must contain."""

    value: float
    low: float
    high: float
    label: str


@dataclass(frozen=True)
class Evidence:
    """What a claim is decided on: ``needed`` units (of what: ``of``), those found, a
    published number to contain, and why units are missing (``missing``)."""

    needed: int
    units: tuple[Unit, ...] = ()
    contains: Contains | None = None
    of: str = "conditions"
    missing: str = "no records"


SUPPORTS, CONTRADICTS, UNDECIDED = "supports", "contradicts", "undecided"


def outcome(unit: Unit) -> str:
    """The ladder's first rung: whether one unit supports the claim, contradicts it, or
    leaves it undecided.

    * a difference (:class:`Contrast`) supports when significant in the claimed direction
      (the CI on that side of 1 and, unless judged by the CI alone, p < ALPHA); a claimed
      advantage that the paired trials do not show contradicts the claim;
    * a match (:class:`Band`) supports when the CI lies within the band, contradicts when
      the CI excludes 1;
    * a bound (:class:`Bound`) supports when the whole CI satisfies it, contradicts when
      none of it does (unless it cannot refute).
    """
    if isinstance(unit, Contrast):
        side = unit.high < 1 if unit.expect == "lower" else unit.low > 1
        significant = side and (unit.p is None or unit.p < ALPHA)
        return SUPPORTS if significant else CONTRADICTS
    if isinstance(unit, Band):
        if unit.low >= 1 - unit.margin and unit.high <= 1 + unit.margin:
            return SUPPORTS
        return CONTRADICTS if unit.low > 1 or unit.high < 1 else UNDECIDED
    holds = {"below": lambda x: x < unit.limit, "at_most": lambda x: x <= unit.limit}.get(
        unit.side, lambda x: x >= unit.limit
    )
    if holds(unit.low) and holds(unit.high):
        return SUPPORTS
    if not holds(unit.low) and not holds(unit.high) and unit.refutes:
        return CONTRADICTS
    return UNDECIDED


@dataclass(frozen=True)
class Decision:
    label: str
    reason: str


def decide(evidence: Evidence) -> Decision:
    """The rule ladder every claim goes down, first rung that applies:

    1. fewer units found than the claim needs (or none): cannot tell;
    2. a unit contradicts the claim: does not hold;
    3. the CI that should contain a published number does not: does not hold;
    4. a unit is undecided: cannot tell;
    5. otherwise (every unit supports it, the published number inside): holds.
    """
    units, n = evidence.units, len(evidence.units)
    if n == 0 or n < evidence.needed:
        return Decision(UNKNOWN, f"{evidence.missing}: {n} of {evidence.needed} {evidence.of} to decide on")
    outcomes = [outcome(u) for u in units]

    def those(kind: str) -> list[str]:
        return [u.label for u, o in zip(units, outcomes, strict=True) if o == kind]

    if against := those(CONTRADICTS):
        return Decision(FAILS, f"contradicted on {len(against)} of {n} {evidence.of}: {', '.join(against)}")
    c = evidence.contains
    if c is not None and not c.low <= c.value <= c.high:
        return Decision(
            FAILS, f"the published {c.value:g} lies outside {c.label} [{c.low:.2f}, {c.high:.2f}]"
        )
    if undecided := those(UNDECIDED):
        return Decision(
            UNKNOWN, f"undecided on {len(undecided)} of {n} {evidence.of}: {', '.join(undecided)}"
        )
    inside = f", its CI containing the published {c.value:g}" if c is not None else ""
    return Decision(HOLDS, f"shown on all {n} {evidence.of}{inside}")


# --- paired comparisons on the records ---------------------------------------------------


@dataclass(frozen=True)
class Paired:
    """``a`` against ``b`` on one condition's common trials."""

    system: str
    split: str
    ratio: float
    low: float
    high: float
    p: float
    n: int

    @property
    def label(self) -> str:
        return f"{_short(self.system)} {self.split}"

    def text(self) -> str:
        return f"{self.label} {self.ratio:.2f} [{self.low:.2f}, {self.high:.2f}]"

    def contrast(self, expect: Literal["lower", "higher"], with_p: bool = True) -> Contrast:
        return Contrast(self.label, self.ratio, self.low, self.high, self.p if with_p else None, expect)


def _short(system: str) -> str:
    return {"rabinovich_fabrikant": "RF", "lorenz63": "L63", "lorenz96": "L96", "hyper5d": "H5D"}.get(
        system, system.capitalize()
    )


def _scores(frame: pd.DataFrame, method: str, system: str, split: str, column: str = SCORE) -> pd.Series:
    hit = frame[(frame.method == method) & (frame.system == system) & (frame.split == split)]
    return hit.set_index("trial")[column].astype(float) if column in hit else pd.Series(dtype=float)


def paired(
    frame: pd.DataFrame, a: str, b: str, system: str, split: str, column: str = SCORE
) -> Paired | None:
    """mean(a) / mean(b) on the trials both have, its CI and the paired Wilcoxon p."""
    sa, sb = _scores(frame, a, system, split, column), _scores(frame, b, system, split, column)
    common = sa.index.intersection(sb.index)
    if len(common) < 2:
        return None
    x, y = sa.loc[common].to_numpy(), sb.loc[common].to_numpy()
    ratio, low, high = paired_ratio(x, y)
    return Paired(system, split, ratio, low, high, wilcoxon_paired(x, y), len(common))


def _adjusted(results: list[Paired]) -> list[Paired]:
    """The same comparisons with their p-values Holm-adjusted together."""
    adjusted = holm([p.p for p in results])
    return [
        Paired(p.system, p.split, p.ratio, p.low, p.high, q, p.n)
        for p, q in zip(results, adjusted, strict=True)
    ]


def _compare(frame: pd.DataFrame, a: str, b: str, conditions: Sequence[tuple[str, str]]) -> list[Paired]:
    found = [paired(frame, a, b, s, split) for s, split in conditions]
    return _adjusted([p for p in found if p is not None])


def _better(p: Paired) -> bool:
    """``a`` significantly more accurate (the ladder's rule for a claimed difference)."""
    return outcome(p.contrast("lower")) == SUPPORTS


def _worse(p: Paired) -> bool:
    return outcome(p.contrast("higher")) == SUPPORTS


def _tally(results: list[Paired]) -> str:
    if not results:
        return "no paired records"
    better = sum(_better(p) for p in results)
    worse = sum(_worse(p) for p in results)
    return f"better on {better}, worse on {worse}, tied on {len(results) - better - worse} of {len(results)}"


def _listed(texts: list[str], limit: int, more: bool = True) -> str:
    """The first ``limit`` texts, and "..." when there are more."""
    return "; ".join(texts[:limit]) + ("; ..." if more and len(texts) > limit else "")


# --- the evidence of each kind of test ----------------------------------------------------


@dataclass(frozen=True)
class Inputs:
    """What the verdict reads: the latest per-trial records, the ablation's and the
    dynamics cards by system."""

    frame: pd.DataFrame
    ablation: pd.DataFrame
    cards: dict[str, DynamicsCard]


Fields = dict[str, str]
Gather = Callable[..., tuple[Evidence, Fields]]


def _conditions_evidence(results: list[Paired], expect: str, needed: int, **kw) -> Evidence:
    return Evidence(needed, tuple(p.contrast(expect) for p in results), **kw)  # type: ignore[arg-type]


def evidence_paired_superiority(
    t: PairedSuperiority, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """``a`` against ``b`` on each of the claim's conditions, Holm over them."""
    results = _compare(data.frame, t.a, t.b, t.conditions())
    fields = {"effects": _listed([p.text() for p in results], 4), "tally": _tally(results)}
    if t.also_against:
        fields["also_tally"] = _tally(_compare(data.frame, t.a, t.also_against, t.conditions()))
    if t.tally_on:
        wide = [(s, split) for s in t.tally_on.systems for split in t.tally_on.splits]
        fields["wide_tally"] = _tally(_compare(data.frame, t.a, t.b, wide))
    return _conditions_evidence(results, "lower", len(t.conditions())), fields


def evidence_published_factor(t: PublishedFactor, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """``a / b`` on one condition, and the published factor it should contain."""
    factor = spec.number(t.contains)
    p = paired(data.frame, t.a, t.b, t.system, t.split)
    if p is None:
        return Evidence(1, of="condition"), {}
    fields = {"ratio": f"{p.ratio:.2f}", "low": f"{p.low:.2f}", "high": f"{p.high:.2f}", "p": f"{p.p:.2g}"}
    expect = "higher" if factor > 1 else "lower"
    return Evidence(1, (p.contrast(expect),), Contains(factor, p.low, p.high, p.label), "condition"), fields


def evidence_up_to_factor(t: UpToFactor, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """``a / b`` on every condition (Holm), and the largest ratio's CI against the published
    "up to" factor."""
    results = _compare(data.frame, t.a, t.b, t.conditions())
    if not results:
        return Evidence(len(t.conditions())), {}
    best = max(results, key=lambda p: p.ratio)
    contains = Contains(spec.number(t.contains), best.low, best.high, f"the largest ratio ({best.label})")
    evidence = _conditions_evidence(results, "higher", len(t.conditions()), contains=contains)
    return evidence, {"largest": best.text()}


def evidence_ablation_superiority(
    t: AblationSuperiority, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """Each positive weight against weight 0, per system: the ablation's (system, lambda)
    points."""
    zero = ablation_label(t.method, t.baseline)
    points = []
    for system, split in t.conditions():
        for lam in t.lambdas:
            p = (
                paired(data.ablation, ablation_label(t.method, lam), zero, system, split)
                if not data.ablation.empty
                else None
            )
            if p is not None:
                points.append((system, lam, p))
    needed = len(t.conditions()) * len(t.lambdas)
    if not points:
        return Evidence(needed, of="(system, lambda) points", missing="no ablation records"), {}
    adjusted = _adjusted([p for _, _, p in points]) if t.wilcoxon else [p for _, _, p in points]
    units = tuple(
        Contrast(
            f"{_short(s)} lambda = {lam:g}", p.ratio, p.low, p.high, p.p if t.wilcoxon else None, "lower"
        )
        for (s, lam, _), p in zip(points, adjusted, strict=True)
    )
    s, lam, w = max(points, key=lambda r: r[2].ratio)
    fields = {
        "lower": str(sum(p.ratio < 1 for _, _, p in points)),
        "worst": f"{_short(s)} lambda = {lam:g}: {w.ratio:.2f} [{w.low:.2f}, {w.high:.2f}]",
    }
    return Evidence(needed, units, of="(system, lambda) points"), fields


def evidence_parameter_mape(t: ParameterMape, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The method's MAPE of the parameter with its CI, below the midpoint floor, and the
    published MAPE it should contain."""
    frame = data.frame
    column, floor_column = f"m.mape.{t.parameter}", f"m.mape_midpoint.{t.parameter}"
    g = frame[(frame.method == t.method) & (frame.system == t.system) & (frame.split == t.split)]
    other = frame[(frame.method == t.compare) & (frame.system == t.system) & (frame.split == t.split)]
    other_mape = float(np.nanmean(other[column])) if column in other and len(other) else float("nan")
    floor = (
        float(np.nanmean(g[floor_column].to_numpy(dtype=float))) if floor_column in g and len(g) else np.nan
    )
    fields = {k: f"{x:.1f}" for k, x in (("floor", floor), ("other", other_mape)) if np.isfinite(x)}
    if g.empty or column not in g or not np.isfinite(floor):
        return Evidence(1, of="estimate", missing=f"no {t.parameter} MAPE with its floor"), fields
    s = summarise(g[column].to_numpy(dtype=float))
    fields |= {"mean": f"{s.mean:.1f}", "low": f"{s.ci_low:.1f}", "high": f"{s.ci_high:.1f}"}
    unit = Bound(f"{t.parameter} MAPE below the midpoint floor", s.mean, s.ci_low, s.ci_high, floor, "below")
    contains = Contains(spec.number(t.contains), s.ci_low, s.ci_high, f"the {t.parameter} MAPE")
    return Evidence(1, (unit,), contains, "estimate"), fields


def _mle_ratios(
    frame: pd.DataFrame, test: LyapunovEquivalence | LyapunovCollapse
) -> tuple[int, list[tuple[str, tuple[float, float, float]]]]:
    """The conditions whose truth is chaotic (mean MLE of the truth above the threshold, over
    every method's records) and, on those where the method has records, the paired ratio
    of its reconstruction's MLE to the truth's."""
    chaotic, found = 0, []
    if "m.mle_truth" not in frame or "m.mle_reconstruction" not in frame:
        return chaotic, found
    for system, split in test.conditions():
        condition = frame[(frame.system == system) & (frame.split == split)]
        truth = condition["m.mle_truth"].to_numpy(dtype=float)
        if not (len(truth) and np.isfinite(truth).any() and np.nanmean(truth) >= test.chaotic_mle):
            continue
        chaotic += 1
        g = condition[condition.method == test.method]
        if len(g) >= 2:
            rec, own = g["m.mle_reconstruction"].to_numpy(dtype=float), g["m.mle_truth"].to_numpy(dtype=float)
            found.append((f"{_short(system)} {split}", paired_ratio(rec, own)))
    return chaotic, found


def _mle_text(found: list[tuple[str, tuple[float, float, float]]]) -> str:
    return _listed([f"{label} {r[0]:.2f} [{r[1]:.2f}, {r[2]:.2f}]" for label, r in found], 4, more=False)


def evidence_lyapunov_equivalence(
    t: LyapunovEquivalence, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """The MLE ratio on each chaotic condition, against the band 1 +- margin."""
    chaotic, found = _mle_ratios(data.frame, t)
    units = tuple(Band(label, *r, t.margin) for label, r in found)
    above = sum(r[1] > 1 for _, r in found)
    fields = {
        "effects": _mle_text(found),
        "below": str(sum(r[2] < 1 for _, r in found)),
        "above": f", above it on {above}" if above else "",
    }
    return Evidence(chaotic, units, missing="no chaotic condition with records"), fields


def evidence_lyapunov_collapse(t: LyapunovCollapse, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The MLE ratio on each chaotic condition, against the collapse limit."""
    chaotic, found = _mle_ratios(data.frame, t)
    units = tuple(Bound(label, r[0], r[1], r[2], t.limit, "below") for label, r in found)
    return Evidence(chaotic, units, missing="no chaotic condition with records"), {
        "effects": _mle_text(found)
    }


def evidence_strongest_of(t: StrongestOf, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The method against the best of a set on each condition, Holm over the conditions."""
    frame, found = data.frame, []
    for system, split in t.conditions():
        means = {
            m: float(_scores(frame, m, system, split).mean())
            for m in t.against
            if len(_scores(frame, m, system, split))
        }
        if not means or not len(_scores(frame, t.method, system, split)):
            continue
        strongest = min(means, key=means.get)
        p = paired(frame, t.method, strongest, system, split)
        if p is not None:
            found.append((strongest, p))
    results = _adjusted([p for _, p in found])
    against = [m for m, _ in found]
    lines = [
        f"{p.label} vs {m} {p.ratio:.2f} [{p.low:.2f}, {p.high:.2f}]"
        for m, p in zip(against, results, strict=True)
    ]
    return _conditions_evidence(results, "lower", len(t.conditions())), {"effects": _listed(lines, 3)}


def evidence_strongest_non_oracle(
    t: StrongestNonOracle, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """The method against the candidate with the lowest mean RMSE over all its records."""
    frame = data.frame
    candidates = [m for m in t.candidates if (frame.method == m).any()]
    if not candidates:
        return Evidence(len(t.conditions()), missing="no records of " + ", ".join(t.candidates)), {}
    strongest = min(candidates, key=lambda m: float(frame[frame.method == m][SCORE].mean()))
    results = _compare(frame, t.method, strongest, t.conditions())
    fields = {
        "against": strongest,
        "effects": _listed([p.text() for p in results], 4),
        "tally": _tally(results),
    }
    return _conditions_evidence(results, "lower", len(t.conditions())), fields


@dataclass(frozen=True)
class CardFacts:
    """What the verdict reads from a dynamics card."""

    n_positive: int | None
    exponents: list[float | None]
    label_counts: dict[str, dict[str, int]]
    radii: list[float]
    ratios: list[float]


def card_facts(card: DynamicsCard) -> CardFacts:
    """The only lines that know the layout of a dynamics card."""
    canonical = card.canonical
    trials = [t for split in TEST_SPLITS for t in card.splits[split].trials]
    return CardFacts(
        n_positive=canonical.n_positive,
        exponents=list(canonical.exponents),
        label_counts={split: card.splits[split].label_counts for split in TEST_SPLITS},
        radii=[t.stiffness.radius_max for t in trials],
        ratios=[t.stiffness.ratio_median for t in trials],
    )


NO_CARD = "the dynamics card (pidm-bench dynamics) has not been rendered"


def evidence_spectrum(t: Spectrum, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The positive exponents at the canonical parameters and the trajectories so labelled."""
    card = data.cards.get(t.system)
    if card is None:
        return Evidence(2, of="criteria", missing=NO_CARD), {}
    facts = card_facts(card)
    labelled = sum(c.get(t.label, 0) for c in facts.label_counts.values())
    fields = {
        "positive_found": f"{facts.n_positive}",
        "spectrum": ", ".join(f"{v:.3f}" for v in facts.exponents[:3] if v is not None),
        "labels": "; ".join(
            f"{split}: " + ", ".join(f"{k} {v}" for k, v in c.items() if v)
            for split, c in facts.label_counts.items()
        ),
    }
    units = [Bound.point(f"test trajectories labelled {t.label}", labelled, 1, "at_least")]
    if facts.n_positive is not None:
        units.insert(
            0,
            Bound.point(
                "canonical positive exponents", facts.n_positive, spec.number(t.positive), "at_least"
            ),
        )
    return Evidence(2, tuple(units), of="criteria", missing="no positive count in the card"), fields


def evidence_stiffness(t: Stiffness, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The largest Jacobian eigenvalue modulus over the test windows."""
    card = data.cards.get(t.system)
    if card is None:
        return Evidence(1, of="criterion", missing=NO_CARD), {}
    facts = card_facts(card)
    if not facts.radii:
        return Evidence(1, of="criterion", missing="no stiffness in the card"), {}
    largest = max(facts.radii)
    fields = {"largest": f"{largest:.1f}", "ratio": f"{np.median(facts.ratios):.1f}"}
    unit = Bound.point("largest eigenvalue modulus", largest, spec.number(t.at_least), "at_least")
    return Evidence(1, (unit,), of="criterion"), fields


def evidence_speed(t: Speed, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """Seconds per trajectory of the method, and as a multiple of the other's."""
    column, frame = "t.reconstruct_seconds", data.frame
    if column not in frame:
        return Evidence(2, of="criteria", missing="no timings in the records"), {}
    ours = frame[frame.method == t.method][column].astype(float)
    other = frame[frame.method == t.against][column].astype(float)
    if ours.empty or other.empty:
        return Evidence(2, of="criteria", missing="no timings in the records"), {}
    ratio = float(ours.mean() / other.mean())
    fields = {"seconds": f"{ours.mean():.2f}", "other": f"{other.mean():.3f}", "ratio": f"{ratio:.0f}"}
    units = (
        Bound.point(
            "seconds per trajectory", float(ours.mean()), spec.number(t.at_most_seconds), "at_most", False
        ),
        Bound.point(f"multiple of {t.against}'s time", ratio, t.at_most_ratio, "at_most"),
    )
    return Evidence(2, units, of="criteria"), fields


KINDS: dict[str, Gather] = {
    "paired_superiority": evidence_paired_superiority,
    "published_factor": evidence_published_factor,
    "up_to_factor": evidence_up_to_factor,
    "ablation_superiority": evidence_ablation_superiority,
    "parameter_mape": evidence_parameter_mape,
    "lyapunov_equivalence": evidence_lyapunov_equivalence,
    "lyapunov_collapse": evidence_lyapunov_collapse,
    "strongest_of": evidence_strongest_of,
    "strongest_non_oracle": evidence_strongest_non_oracle,
    "spectrum": evidence_spectrum,
    "stiffness": evidence_stiffness,
    "speed": evidence_speed,
}


# --- the verdict ---------------------------------------------------------------------------


class _Filled(dict):
    """Template fields; one the evidence could not fill shows as a dash."""

    def __missing__(self, key: str) -> str:
        return MISSING_EFFECT


def judge(spec: ClaimSpec, data: Inputs) -> Claim:
    """One claim: its kind's evidence, the ladder's decision, and the verdict's line."""
    evidence, found = KINDS[spec.test.kind](spec.test, spec, data)
    decision = decide(evidence)
    params = {
        k: f"{v:g}" if isinstance(v, float) else str(v)
        for k, v in spec.test.model_dump().items()
        if isinstance(v, str | int | float) and not isinstance(v, bool)
    }
    fields = _Filled(params)
    fields.update({k: f"{p.value:g}" for k, p in spec.published.items()})
    fields.update(
        n=str(evidence.needed),
        found=str(len(evidence.units)),
        supported=str(sum(outcome(u) == SUPPORTS for u in evidence.units)),
    )
    fields.update(found)
    effect = (
        spec.test.effect.format_map(fields) if evidence.units else f"{MISSING_EFFECT} ({decision.reason})"
    )
    return Claim(
        spec.text,
        spec.where,
        spec.test.describe.format_map(fields),
        effect,
        decision.label,
        spec.shown_in,
        decision.reason,
        spec.id,
    )


def evaluate(frame: pd.DataFrame, ablation: pd.DataFrame, cards: dict[str, DynamicsCard]) -> list[Claim]:
    """Every claim of the claims file, in its order, judged on the records."""
    data = Inputs(frame, ablation, cards)
    return [judge(spec, data) for spec in load_claims().claims]


def verdict_rows(
    frame: pd.DataFrame, ablation: pd.DataFrame, cards: dict[str, DynamicsCard]
) -> list[list[str]]:
    """The verdict table's rows, from the latest per-trial records (``frame``), the ablation's
    and the dynamics cards."""
    return [claim.row() for claim in evaluate(frame, ablation, cards)]

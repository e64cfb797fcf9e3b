"""The verdict: each quantitative or comparative claim of the paper (abstract,
contributions, results, captions, conclusion), tested on our records, one line each, graded
by the one rule of :mod:`pidm_bench.render.grading` (holds; holds, stronger than published;
direction holds, magnitude smaller or larger; not supported; contradicted; premise false;
untestable here), with the effect size and its 95% CI, the rung of the rule that decided it,
the verdict it would get with the paper's own published PIDM-DP numbers in place of ours
(is the verdict an artefact of our CPU budget?) and the table that shows it.

The claims are data (``pidm_bench/reference/claims.json``, read by
:mod:`pidm_bench.render.claims`): their text, where they stand in the paper, the numbers
they assert and the kind and parameters of the test that decides them. Here, one function
per kind of test gathers the evidence from the records (:data:`KINDS`);
:func:`~pidm_bench.render.grading.decide` turns any claim's evidence into its grade.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Literal

import numpy as np
import pandas as pd

from pidm_bench.core.kinds import FAILED
from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.render.ablation import ablation_label
from pidm_bench.render.claims import (
    AblationRobustness,
    AblationSuperiority,
    BestCrps,
    ChaoticCount,
    ClaimSpec,
    CostRatio,
    Coverage,
    EstimatorError,
    GuidanceHealth,
    Identification,
    IntegratorAgreement,
    LyapunovCollapse,
    LyapunovEquivalence,
    PairedEquivalence,
    PairedSuperiority,
    ParameterMape,
    ParameterRange,
    PublishedFactor,
    SignificantCount,
    Spectrum,
    Speed,
    Stiffness,
    StrongestOf,
    UpToFactor,
    load_claims,
    paper_tables,
)
from pidm_bench.render.formats import PAPER_METHOD
from pidm_bench.render.grading import (
    CATEGORIES,
    NULL,
    PREMISE_FALSE,
    SUPPORTS,
    Band,
    Bound,
    Contrast,
    Evidence,
    Magnitude,
    decide,
    outcome,
)
from pidm_bench.render.probabilistic import crps_scores
from pidm_bench.science.probabilistic import coverage_key
from pidm_bench.science.statistics import (
    ddof1_std,
    equivalence_from_summary,
    holm,
    paired_ratio,
    summarise,
    welch_from_summary,
    wilcoxon_paired,
)
from pidm_bench.store.dynamics_card import DynamicsCard
from pidm_bench.store.results import SCORE
from pidm_bench.systems import PREMISE_SYSTEM_NAMES, get_system

MISSING_EFFECT = "—"
# the verdict beside the claim, where a reader (and a narrow screen) looks first
HEADERS = [
    "claim of the paper",
    "verdict",
    "effect (95% CI)",
    "rule",
    "with the paper's PIDM-DP numbers",
    "what we test",
    "where",
    "shown in",
]
NOT_ACCURACY = "not an accuracy claim"
NO_PUBLISHED = "not asked: the paper publishes no PIDM-DP numbers on these systems"


@dataclass
class Claim:
    """One line of the verdict: the claim, its test, effect, graded verdict, the rung of the
    rule that decided it (and why: ``reason``, not a column), and the verdict it would get with
    the paper's own PIDM-DP numbers in place of ours (``budget``)."""

    claim: str
    source: str
    test: str
    effect: str
    verdict: str
    shown_in: str
    reason: str = ""
    id: str = ""
    rule: str = ""
    budget: str = NOT_ACCURACY

    def row(self) -> list[str]:
        """The cells in the order of :data:`HEADERS`."""
        return [
            self.claim,
            self.verdict,
            self.effect,
            f"{self.rule}: {self.reason}" if self.rule else self.reason,
            self.budget,
            self.test,
            self.source,
            self.shown_in,
        ]


# --- paired comparisons on the records ---------------------------------------------------


@dataclass(frozen=True)
class Paired:
    """``a`` against ``b`` on one condition: the ratio of means with its CI, the p-value
    (paired Wilcoxon; Welch where ``a`` or ``b`` is a published summary), the median
    paired difference (None when unpaired) and the number of trials."""

    system: str
    split: str
    ratio: float
    low: float
    high: float
    p: float
    n: int
    median_shift: float | None = None

    @property
    def label(self) -> str:
        return f"{_title(self.system)} {self.split.upper()}"

    def text(self) -> str:
        return f"{self.label} {self.ratio:.2f} [{self.low:.2f}, {self.high:.2f}]"

    def contrast(self, expect: Literal["lower", "higher"], with_p: bool = True) -> Contrast:
        return Contrast(
            self.label, self.ratio, self.low, self.high, self.p if with_p else None, expect, self.median_shift
        )

    def band(self, margin: float) -> Band:
        return Band(self.label, self.ratio, self.low, self.high, margin)


def _title(system: str) -> str:
    """A system as every page names it (its title)."""
    return get_system(system).title


def _scores(frame: pd.DataFrame, method: str, system: str, split: str, column: str = SCORE) -> pd.Series:
    if column not in frame:
        return pd.Series(dtype=float)
    hit = frame[(frame.method == method) & (frame.system == system) & (frame.split == split)]
    return hit.set_index("trial")[column].astype(float)


def paired_arrays(x: np.ndarray, y: np.ndarray, system: str, split: str) -> Paired | None:
    """mean(x) / mean(y) over paired trials, its CI, the Wilcoxon p and the median difference."""
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if len(x) < 2:
        return None
    ratio, low, high = paired_ratio(x, y)
    return Paired(system, split, ratio, low, high, wilcoxon_paired(x, y), len(x), float(np.median(x - y)))


def paired(
    frame: pd.DataFrame, a: str, b: str, system: str, split: str, column: str = SCORE
) -> Paired | None:
    """mean(a) / mean(b) on the trials both have, its CI and the paired Wilcoxon p."""
    sa, sb = _scores(frame, a, system, split, column), _scores(frame, b, system, split, column)
    common = sa.index.intersection(sb.index)
    return paired_arrays(sa.loc[common].to_numpy(), sb.loc[common].to_numpy(), system, split)


@cache
def _published_pidm_dp() -> dict[tuple[str, str], tuple[float, float, int]]:
    """The paper's own PIDM-DP RMSE per condition (Table grand summary): mean, std converted
    from ddof 0 to ddof 1, and n."""
    table = paper_tables()["grand_summary"]
    n = int(table["n_trials"])
    return {
        (row["system"], row["split"]): (row["pidm-dp"][0], ddof1_std(row["pidm-dp"][1], n), n)
        for row in table["rows"]
    }


def _against_published(
    ours: pd.Series, summary: tuple[float, float, int], system: str, split: str, ours_first: bool
) -> Paired | None:
    """Our trials of one method against a published mean/std/n: unpaired (Welch, and the
    delta-method CI of the ratio of means)."""
    x = ours.to_numpy(dtype=float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return None
    mean, std, n = float(x.mean()), float(x.std(ddof=1)), len(x)
    first, second = ((mean, std, n), summary) if ours_first else (summary, (mean, std, n))
    e = equivalence_from_summary(*first, *second)
    if not np.isfinite(e.ratio):
        return None
    return Paired(system, split, e.ratio, e.ratio_low, e.ratio_high, welch_from_summary(*first, *second), n)


@dataclass(frozen=True)
class Inputs:
    """What the verdict reads: the latest per-trial records, the ablation's and the
    dynamics cards by system. ``published``: the budget check's paper PIDM-DP summaries by
    condition, used in place of our pidm-dp trials in every RMSE comparison (None: ours).
    ``samples``: the probabilistic sweep's latest records (K samples per trial; None: no
    sweep was run)."""

    frame: pd.DataFrame
    ablation: pd.DataFrame
    cards: dict[str, DynamicsCard]
    published: dict[tuple[str, str], tuple[float, float, int]] | None = None
    samples: pd.DataFrame | None = None

    def paired(self, a: str, b: str, system: str, split: str) -> Paired | None:
        """``a`` against ``b`` on one condition, from the published summary where asked."""
        if self.published is None or PAPER_METHOD not in (a, b):
            return paired(self.frame, a, b, system, split)
        summary = self.published.get((system, split))
        if summary is None or a == b:
            return None
        other = b if a == PAPER_METHOD else a
        return _against_published(
            _scores(self.frame, other, system, split), summary, system, split, ours_first=a == other
        )

    def compare(self, a: str, b: str, conditions: Sequence[tuple[str, str]]) -> list[Paired]:
        """``a`` against ``b`` on each condition that has both, Holm-adjusted together."""
        return _adjusted([p for s, split in conditions if (p := self.paired(a, b, s, split)) is not None])


def _adjusted(results: list[Paired]) -> list[Paired]:
    """The same comparisons with their p-values Holm-adjusted together."""
    adjusted = holm([p.p for p in results])
    return [
        Paired(p.system, p.split, p.ratio, p.low, p.high, q, p.n, p.median_shift)
        for p, q in zip(results, adjusted, strict=True)
    ]


def _better(p: Paired) -> bool:
    """``a`` significantly more accurate (the rule for a claimed difference)."""
    return outcome(p.contrast("lower")) == SUPPORTS


def _worse(p: Paired) -> bool:
    return outcome(p.contrast("higher")) == SUPPORTS


def _tally(results: list[Paired]) -> str:
    if not results:
        return "no paired records"
    better = sum(_better(p) for p in results)
    worse = sum(_worse(p) for p in results)
    return f"better on {better}, worse on {worse}, tied on {len(results) - better - worse} of {len(results)}"


def _listed(texts: list[str]) -> str:
    return "; ".join(texts)


# --- the evidence of each kind of test ----------------------------------------------------


Fields = dict[str, str]
Gather = Callable[..., tuple[Evidence, Fields]]


def _conditions_evidence(results: list[Paired], expect: str, needed: int, **kw) -> Evidence:
    return Evidence(needed, tuple(p.contrast(expect) for p in results), **kw)  # type: ignore[arg-type]


def evidence_paired_superiority(
    t: PairedSuperiority, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """``a`` against ``b`` (and each of ``also_decisive``) on each of the claim's conditions,
    Holm over all of them."""
    rivals = [t.b, *t.also_decisive]
    found = [
        (rival, p)
        for rival in rivals
        for s, split in t.conditions()
        if (p := data.paired(t.a, rival, s, split))
    ]
    results = _adjusted([p for _, p in found])
    multi = len(rivals) > 1
    vs = [f" vs {rival}" if multi else "" for rival, _ in found]
    texts = [p.text() + v for p, v in zip(results, vs, strict=True)]
    fields = {"effects": _listed(texts), "tally": _tally(results)}
    if t.also_against:
        fields["also_tally"] = _tally(data.compare(t.a, t.also_against, t.conditions()))
    if t.tally_on:
        wide = [(s, split) for s in t.tally_on.systems for split in t.tally_on.splits]
        fields["wide_tally"] = _tally(data.compare(t.a, t.b, wide))
    units = tuple(
        Contrast(p.label + v, p.ratio, p.low, p.high, p.p, "lower", p.median_shift)
        for p, v in zip(results, vs, strict=True)
    )
    return Evidence(len(t.conditions()) * len(rivals), units), fields


def evidence_paired_equivalence(
    t: PairedEquivalence, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """``a`` and ``b`` claimed alike (the paper found no significant difference): equivalent
    when the ratio CI lies within 1 +- margin, different when it excludes 1."""
    results = data.compare(t.a, t.b, t.conditions())
    fields = {"effects": _listed([f"{p.text()}, p = {p.p:.2g}" for p in results]), "tally": _tally(results)}
    return Evidence(len(t.conditions()), tuple(_tie(p, t.margin) for p in results)), fields


def evidence_coverage(t: Coverage, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """Coverage of the central ``level``% interval against its nominal value, per condition
    of the probabilistic sweep: the mean over trials with its BCa CI, both over the nominal
    (a Band: within 1 +- margin holds, a CI that excludes the nominal contradicts)."""
    nominal = t.level / 100
    column = f"m.{coverage_key(nominal)}"
    frame = data.samples
    units: list[Band] = []
    texts: list[str] = []
    scored = frame is not None and not frame.empty and column in frame
    for system, split in t.conditions() if scored else []:
        rows = frame[(frame.method == t.method) & (frame.system == system) & (frame.split == split)]
        s = summarise(rows[column].to_numpy(dtype=float))
        if s.n == 0:
            continue
        label = f"{_title(system)} {split.upper()}"
        units.append(Band(label, s.mean / nominal, s.ci_low / nominal, s.ci_high / nominal, t.margin))
        texts.append(f"{label} {s.mean:.2f} [{s.ci_low:.2f}, {s.ci_high:.2f}]")
    over = sum(u.high < 1 for u in units)
    under = sum(u.low > 1 for u in units)
    tally = f"over-confident on {over}, under-confident on {under}, within the margin on "
    tally += f"{sum(outcome(u) == SUPPORTS for u in units)} of {len(units)}"
    return Evidence(len(t.conditions()), tuple(units)), {"effects": _listed(texts), "tally": tally}


CRPS_SCORE = "crps_score"


def _crps_frame(frame: pd.DataFrame) -> pd.DataFrame:
    """The trials with a CRPS (or a failure), non-oracle only, with ``crps_score``
    (``crps_scores``: a failed trial at 999)."""
    if frame.empty or "m.crps" not in frame:
        return pd.DataFrame(columns=["method", "system", "split", "trial", CRPS_SCORE])
    keep = frame["m.crps_kind"].notna() | (frame["status"] == FAILED)
    keep &= ~frame["oracle"].fillna(False).astype(bool)
    scored = frame[keep].copy()
    scored[CRPS_SCORE] = crps_scores(scored)
    return scored


def evidence_best_crps(t: BestCrps, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """``method``'s K samples against the best other non-oracle method of each condition, by
    CRPS on the probabilistic sweep's trials (the others' from their leaderboard records of
    the same trials), Holm over the conditions."""
    # the others' leaderboard records, and the method's own from the sweep (either may be
    # empty, without columns, where nothing was run)
    parts = [
        frame[(frame.method == t.method) == own]
        for frame, own in ((data.frame, False), (data.samples, True))
        if frame is not None and "method" in frame
    ]
    scored = _crps_frame(pd.concat(parts)) if parts else pd.DataFrame()
    found: list[tuple[str, Paired]] = []
    best: list[tuple[str, str, float]] = []
    for system, split in t.conditions():
        cond = scored[(scored.system == system) & (scored.split == split)]
        trials = set(cond[cond.method == t.method].trial)
        if not trials:
            continue
        # each method's mean over the sweep's trials, only where it has every one of them
        means = {
            m: float(g[CRPS_SCORE].mean())
            for m, g in cond[cond.trial.isin(trials)].groupby("method")
            if set(g.trial) >= trials
        }
        order = sorted(means, key=means.__getitem__)
        label = f"{_title(system)} {split.upper()}"
        best.append((label, order[0], means[order[0]]))
        rival = next((m for m in order if m != t.method), None)
        if rival is not None and (p := paired(cond, t.method, rival, system, split, CRPS_SCORE)):
            found.append((rival, p))
    results = _adjusted([p for _, p in found])
    texts = [f"{p.text()} vs {rival}" for (rival, _), p in zip(found, results, strict=True)]
    leaders = pd.Series([m for _, m, _ in best]).value_counts()
    fields = {
        "effects": _listed(texts),
        "tally": _tally(results),
        "best": _listed([f"{label}: {m} {v:.3f}" for label, m, v in best])
        + " (best on "
        + ", ".join(f"{n} {m}" for m, n in leaders.items())
        + ")",
    }
    units = tuple(
        Contrast(f"{p.label} vs {rival}", p.ratio, p.low, p.high, p.p, "lower", p.median_shift)
        for (rival, _), p in zip(found, results, strict=True)
    )
    return Evidence(len(t.conditions()), units), fields


def _tie(p: Paired, margin: float) -> Band | Contrast:
    """A claimed absence of a significant difference: a significant one (Holm p below alpha,
    the CI on one side of 1) contradicts it however small it is; otherwise the tie holds
    only by equivalence (the CI inside 1 +- margin)."""
    unit = p.contrast("lower")
    found = outcome(unit)
    if found != NULL:  # significant one way: the claimed tie is contradicted either way
        return p.contrast("higher" if found == SUPPORTS else "lower")
    return p.band(margin)


def evidence_significant_count(t: SignificantCount, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """``a`` against each of ``against`` on each condition, Holm over all of them: the
    number significantly in ``a``'s favour against the published count."""
    found = [
        (rival, p)
        for rival in t.against
        for s, split in t.conditions()
        if (p := data.paired(t.a, rival, s, split)) is not None
    ]
    results = _adjusted([p for _, p in found])
    units = tuple(
        Contrast(f"{p.label} vs {rival}", p.ratio, p.low, p.high, p.p, "lower", p.median_shift)
        for (rival, _), p in zip(found, results, strict=True)
    )
    outcomes = [outcome(u) for u in units]
    fields = {
        "favour": str(outcomes.count(SUPPORTS)),
        "against_count": str(outcomes.count("contradicts")),
        "null_list": ", ".join(u.label for u, o in zip(units, outcomes, strict=True) if o == NULL) or "none",
    }
    needed = len(t.conditions()) * len(t.against)
    return Evidence(needed, units, of="tests", required=int(spec.number(t.count))), fields


def evidence_published_factor(t: PublishedFactor, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """``a / b`` on one condition, and the published factor beside its CI."""
    factor = spec.number(t.contains)
    p = data.paired(t.a, t.b, t.system, t.split)
    if p is None:
        return Evidence(1, of="condition"), {}
    fields = {"ratio": f"{p.ratio:.2f}", "low": f"{p.low:.2f}", "high": f"{p.high:.2f}", "p": f"{p.p:.2g}"}
    expect: Literal["lower", "higher"] = "higher" if factor > 1 else "lower"
    magnitude = Magnitude(f"the ratio CI on {p.label}", p.ratio, p.low, p.high, factor, expect)
    return Evidence(1, (p.contrast(expect),), magnitude, "condition"), fields


def evidence_up_to_factor(t: UpToFactor, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """``a / b`` on every condition (Holm), and the largest ratio's CI beside the published
    "up to" factor."""
    results = data.compare(t.a, t.b, t.conditions())
    if not results:
        return Evidence(len(t.conditions())), {}
    best = max(results, key=lambda p: p.ratio)
    magnitude = Magnitude(
        f"the largest ratio's CI ({best.label})",
        best.ratio,
        best.low,
        best.high,
        spec.number(t.contains),
        "higher",
    )
    evidence = _conditions_evidence(results, "higher", len(t.conditions()), magnitude=magnitude)
    return evidence, {"largest": best.text()}


def _ablation_point(
    data: Inputs, method: str, lam: float, reference: float, system: str, split: str
) -> Paired | None:
    if data.ablation.empty:
        return None
    return paired(
        data.ablation, ablation_label(method, lam), ablation_label(method, reference), system, split
    )


def evidence_ablation_superiority(
    t: AblationSuperiority, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """Each positive weight against weight 0, per system: the ablation's (system, lambda)
    points."""
    points = [
        (system, lam, p)
        for system, split in t.conditions()
        for lam in t.lambdas
        if (p := _ablation_point(data, t.method, lam, t.baseline, system, split)) is not None
    ]
    needed = len(t.conditions()) * len(t.lambdas)
    if not points:
        return Evidence(needed, of="(system, lambda) points", missing="no ablation records"), {}
    adjusted = _adjusted([p for _, _, p in points]) if t.wilcoxon else [p for _, _, p in points]
    units = tuple(
        Contrast(
            f"{_title(s)} lambda = {lam:g}", p.ratio, p.low, p.high, p.p if t.wilcoxon else None, "lower"
        )
        for (s, lam, _), p in zip(points, adjusted, strict=True)
    )
    s, lam, w = max(points, key=lambda r: r[2].ratio)
    fields = {
        "lower": str(sum(p.ratio < 1 for _, _, p in points)),
        "worst": f"{_title(s)} lambda = {lam:g}: {w.ratio:.2f} [{w.low:.2f}, {w.high:.2f}]",
    }
    return Evidence(needed, units, of="(system, lambda) points"), fields


def evidence_ablation_robustness(
    t: AblationRobustness, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """Each weight of the robust range against the reference weight (equivalent within the
    margin, by the CI alone at N = 5), and the degrading weight worse than it."""
    units: list[Band | Contrast] = []
    texts = []
    for system, split in t.conditions():
        for lam in t.robust:
            p = _ablation_point(data, t.method, lam, t.reference, system, split)
            if p is not None:
                units.append(Band(f"{_title(system)} lambda = {lam:g}", p.ratio, p.low, p.high, t.margin))
                texts.append(f"{_title(system)} {lam:g}: {p.ratio:.2f} [{p.low:.2f}, {p.high:.2f}]")
        p = _ablation_point(data, t.method, t.degrading, t.reference, system, split)
        if p is not None:
            units.append(
                Contrast(f"{_title(system)} lambda = {t.degrading:g}", p.ratio, p.low, p.high, None, "higher")
            )
            texts.append(f"{_title(system)} {t.degrading:g}: {p.ratio:.2f} [{p.low:.2f}, {p.high:.2f}]")
    needed = len(t.conditions()) * (len(t.robust) + 1)
    return Evidence(needed, tuple(units), of="(system, lambda) points", missing="no ablation records"), {
        "effects": _listed(texts)
    }


def _mape_columns(frame: pd.DataFrame, method: str, system: str, split: str) -> list[str]:
    g = frame[(frame.method == method) & (frame.system == system) & (frame.split == split)]
    return [c for c in frame.columns if c.startswith("m.mape.") and g[c].notna().any()] if len(g) else []


def evidence_parameter_mape(t: ParameterMape, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The method's MAPE of the parameter against the midpoint floor (paired over trials),
    and the published MAPE beside its bootstrap CI."""
    frame = data.frame
    column, floor_column = f"m.mape.{t.parameter}", f"m.mape_midpoint.{t.parameter}"
    other = _scores(frame, t.compare, t.system, t.split, column)
    ours = _scores(frame, t.method, t.system, t.split, column)
    floor = _scores(frame, t.method, t.system, t.split, floor_column)
    fields = {"other": f"{np.nanmean(other):.1f}"} if len(other) else {}
    if ours.empty or floor.empty:
        return Evidence(1, of="estimate", missing=f"no {t.parameter} MAPE with its floor"), fields
    fields["floor"] = f"{np.nanmean(floor):.1f}"
    p = paired_arrays(ours.to_numpy(), floor.loc[ours.index].to_numpy(), t.system, t.split)
    s = summarise(ours.to_numpy(dtype=float))
    fields |= {"mean": f"{s.mean:.1f}", "low": f"{s.ci_low:.1f}", "high": f"{s.ci_high:.1f}"}
    if p is None:
        return Evidence(1, of="estimate", missing=f"no paired {t.parameter} MAPE"), fields
    unit = Contrast(
        f"{t.parameter} MAPE against the midpoint floor", p.ratio, p.low, p.high, p.p, "lower", p.median_shift
    )
    magnitude = Magnitude(
        f"the {t.parameter} MAPE's CI", s.mean, s.ci_low, s.ci_high, spec.number(t.contains), "lower"
    )
    return Evidence(1, (unit,), magnitude, "estimate"), fields


def evidence_identification(t: Identification, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """Every parameter of every listed condition: the method's MAPE against the midpoint
    floor, paired over trials, Holm over all parameters; against each of ``compare`` only
    counted."""
    frame, found, rivals = data.frame, [], {m: [0, 0, 0] for m in t.compare}
    for system, split in t.conditions():
        for column in _mape_columns(frame, t.method, system, split):
            name = column.removeprefix("m.mape.")
            ours = _scores(frame, t.method, system, split, column)
            floor = _scores(frame, t.method, system, split, f"m.mape_midpoint.{name}")
            p = paired_arrays(ours.to_numpy(), floor.reindex(ours.index).to_numpy(), system, split)
            if p is not None:
                found.append((f"{_title(system)} {split.upper()} {name}", p))
            for rival in t.compare:
                q = paired(frame, t.method, rival, system, split, column)
                if q is not None:
                    rivals[rival][0 if _better(q) else 1 if _worse(q) else 2] += 1
    results = _adjusted([p for _, p in found])
    units = tuple(
        Contrast(label, p.ratio, p.low, p.high, p.p, "lower", p.median_shift)
        for (label, _), p in zip(found, results, strict=True)
    )
    outcomes = [outcome(u) for u in units]
    fields = {
        "beats": str(outcomes.count(SUPPORTS)),
        "worse": str(outcomes.count("contradicts")),
        "rivals": "; ".join(
            f"against {m}: better on {b}, worse on {w}, tied on {n}" for m, (b, w, n) in rivals.items()
        ),
    }
    needed = max(len(units), 1)
    return Evidence(needed, units, of="(parameter, condition) pairs", missing="no parameter MAPEs"), fields


def evidence_parameter_range(t: ParameterRange, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """Each listed parameter's MAPE (bootstrap CI) against the range the paper gives its
    group: two bounds each (at least the low end, at most the high end)."""
    units: list[Bound] = []
    texts = []
    for group in t.groups:
        low, high = spec.number(group.low), spec.number(group.high)
        for system, name in group.parameters:
            values = _scores(data.frame, t.method, system, t.split, f"m.mape.{name}").to_numpy()
            values = values[np.isfinite(values)]
            if len(values) < 2:
                continue
            s = summarise(values)
            label = f"{_title(system)} {name} ({group.name} {low:g}-{high:g}%)"
            texts.append(f"{_title(system)} {name} {s.mean:.1f}% [{s.ci_low:.1f}, {s.ci_high:.1f}]")
            units += [
                Bound(label, s.mean, s.ci_low, s.ci_high, low, "at_least"),
                Bound(label, s.mean, s.ci_low, s.ci_high, high, "at_most"),
            ]
    needed = 2 * sum(len(g.parameters) for g in t.groups)
    evidence = Evidence(needed, tuple(units), of="bounds (two per parameter)", missing="no parameter MAPEs")
    return evidence, {"effects": _listed(texts)}


CHAOTIC = ("chaotic", "hyperchaotic")  # spectrum regimes with a positive exponent
MIN_CHAOTIC_TRIALS = 5  # a condition with fewer spectrum-chaotic test trials decides nothing


def chaotic_trials(cards: dict[str, DynamicsCard], system: str, split: str) -> list[int] | None:
    """The test trials of a condition whose Lyapunov spectrum (dynamics card) is chaotic
    (None: no card)."""
    card = cards.get(system)
    if card is None or split not in card.splits:
        return None
    return [t.trial for t in card.splits[split].trials if t.label in CHAOTIC]


def _mle_ratio(frame: pd.DataFrame, method: str, system: str, split: str, trials: list[int]):
    g = frame[(frame.method == method) & (frame.system == system) & (frame.split == split)]
    g = g[g.trial.isin(trials)]
    if len(g) < 2 or "m.mle_reconstruction" not in g:
        return None
    rec, own = g["m.mle_reconstruction"].to_numpy(dtype=float), g["m.mle_truth"].to_numpy(dtype=float)
    keep = np.isfinite(rec) & np.isfinite(own)
    return paired_ratio(rec[keep], own[keep]) if keep.sum() >= 2 else None


def _mle_units(t: LyapunovEquivalence | LyapunovCollapse, data: Inputs):
    """Per condition with enough spectrum-chaotic test trials: the paired ratio of the
    method's reconstructed MLE to the truth's on those trials, and linear-interp's beside
    it as the reference; and the conditions left out, with why."""
    found, reference, left_out = [], {}, []
    for system, split in t.conditions():
        trials = chaotic_trials(data.cards, system, split)
        label = f"{_title(system)} {split.upper()}"
        if trials is None:
            left_out.append(f"{label} (no dynamics card)")
            continue
        if len(trials) < MIN_CHAOTIC_TRIALS:
            left_out.append(f"{label} ({len(trials)} chaotic trials)")
            continue
        r = _mle_ratio(data.frame, t.method, system, split, trials)
        if r is not None:
            found.append((label, len(trials), r))
            reference[label] = _mle_ratio(data.frame, REFERENCE_METHOD, system, split, trials)
    return found, reference, left_out


REFERENCE_METHOD = "linear-interp"  # what a test of topology must beat to discriminate


def _mle_text(found, reference) -> str:
    def one(label, n, r):
        ref = reference.get(label)
        beside = f"; {REFERENCE_METHOD} {ref[0]:.2f} [{ref[1]:.2f}, {ref[2]:.2f}]" if ref else ""
        return f"{label} (n = {n}) {r[0]:.2f} [{r[1]:.2f}, {r[2]:.2f}]{beside}"

    return _listed([one(*f) for f in found])


def evidence_lyapunov_equivalence(
    t: LyapunovEquivalence, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """The MLE ratio on each condition with spectrum-chaotic trials, against 1 +- margin."""
    found, reference, left_out = _mle_units(t, data)
    units = tuple(Band(label, *r, t.margin) for label, _, r in found)
    counts = {"within": 0, "below": 0, "above": 0, "undecided": 0}
    for band in units:
        within = outcome(band) == SUPPORTS
        counts[
            "within" if within else "below" if band.high < 1 else "above" if band.low > 1 else "undecided"
        ] += 1
    fields = {"effects": _mle_text(found, reference), "left_out": ", ".join(left_out) or "none"} | {
        k: str(v) for k, v in counts.items()
    }
    return Evidence(len(found) or 1, units, missing="no condition with spectrum-chaotic trials"), fields


def evidence_lyapunov_collapse(t: LyapunovCollapse, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The MLE ratio on each condition with spectrum-chaotic trials, against the limit."""
    found, reference, left_out = _mle_units(t, data)
    units = tuple(Bound(label, r[0], r[1], r[2], t.limit, "below") for label, _, r in found)
    fields = {"effects": _mle_text(found, reference), "left_out": ", ".join(left_out) or "none"}
    return Evidence(len(found) or 1, units, missing="no condition with spectrum-chaotic trials"), fields


def evidence_strongest_of(t: StrongestOf, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The method against the strongest of ``against`` on each condition (the lowest mean
    RMSE there), Holm over the conditions."""
    found = []
    for system, split in t.conditions():
        means = {m: float(s.mean()) for m in t.against if len(s := _scores(data.frame, m, system, split))}
        if not means:
            continue
        strongest = min(means, key=lambda m: means[m])
        p = data.paired(t.method, strongest, system, split)
        if p is not None:
            found.append((strongest, p))
    results = _adjusted([p for _, p in found])
    lines = [
        f"{p.label} vs {m} {p.ratio:.2f} [{p.low:.2f}, {p.high:.2f}]"
        for (m, _), p in zip(found, results, strict=True)
    ]
    fields = {"effects": _listed(lines), "tally": _tally(results)}
    return _conditions_evidence(results, "lower", len(t.conditions())), fields


@dataclass(frozen=True)
class CardFacts:
    """What the verdict reads from a dynamics card."""

    n_positive: int | None
    label: str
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
        label=canonical.label,
        exponents=list(canonical.exponents),
        label_counts={split: card.splits[split].label_counts for split in TEST_SPLITS},
        radii=[t.stiffness.radius_max for t in trials],
        ratios=[t.stiffness.ratio_median for t in trials],
    )


NO_CARD = "the dynamics card (pidm-bench dynamics) has not been rendered"


def evidence_spectrum(t: Spectrum, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The positive exponents at the canonical parameters (against the published count:
    at least it, or, for ``about``, the count as a size) and the test trajectories so
    labelled."""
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
    if facts.n_positive is None:
        return Evidence(2, tuple(units), of="criteria", missing="no positive count in the card"), fields
    published = spec.number(t.positive)
    if t.about:
        units.insert(0, Bound.point("canonical positive exponents", facts.n_positive, 1, "at_least"))
        m = Magnitude(
            "the canonical count", facts.n_positive, facts.n_positive, facts.n_positive, published, None
        )
        return Evidence(2, tuple(units), m, of="criteria"), fields
    units.insert(0, Bound.point("canonical positive exponents", facts.n_positive, published, "at_least"))
    return Evidence(2, tuple(units), of="criteria"), fields


def evidence_chaotic_count(t: ChaoticCount, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """How many of the systems are chaotic by their spectrum at the canonical parameters."""
    facts = {s: card_facts(data.cards[s]) for s in t.systems if s in data.cards}
    if len(facts) < len(t.systems):
        return Evidence(1, of="criterion", missing=NO_CARD), {}
    chaotic = [s for s, f in facts.items() if f.label in CHAOTIC]
    fields = {
        "chaotic": str(len(chaotic)),
        "labels": ", ".join(f"{_title(s)} {f.label}" for s, f in facts.items()),
    }
    unit = Bound.point(
        "systems chaotic at the canonical parameters", len(chaotic), spec.number(t.count), "at_least"
    )
    return Evidence(1, (unit,), of="criterion"), fields


def evidence_stiffness(t: Stiffness, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The largest Jacobian eigenvalue modulus over the test windows."""
    card = data.cards.get(t.system)
    if card is None:
        return Evidence(1, of="criterion", missing=NO_CARD), {}
    facts = card_facts(card)
    if not facts.radii:
        return Evidence(1, of="criterion", missing="no stiffness in the card"), {}
    largest, smallest_ratio = max(facts.radii), min(facts.ratios)
    fields = {
        "largest": f"{largest:.1f}",
        "ratio": f"{np.median(facts.ratios):.1f}",
        "smallest_ratio": f"{smallest_ratio:.1f}",
    }
    if t.measure == "ratio":
        what, value = "smallest per-trajectory median stiffness ratio", smallest_ratio
    else:
        what, value = "largest eigenvalue modulus", largest
    unit = Bound.point(what, value, spec.number(t.at_least), "at_least")
    return Evidence(1, (unit,), of="criterion"), fields


def _seconds(frame: pd.DataFrame, method: str) -> pd.Series:
    column = "t.reconstruct_seconds"
    return frame[frame.method == method][column].astype(float) if column in frame else pd.Series(dtype=float)


def evidence_speed(t: Speed, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """Seconds per trajectory of the method, and as a multiple of the other's."""
    ours, other = _seconds(data.frame, t.method), _seconds(data.frame, t.against)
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


def evidence_cost_ratio(t: CostRatio, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The method's seconds per trajectory as a multiple of the other's, on the same CPU,
    beside the paper's multiple (a size that favours neither side)."""
    ours, other = _seconds(data.frame, t.method), _seconds(data.frame, t.against)
    if ours.empty or other.empty:
        return Evidence(1, of="criterion", missing="no timings in the records"), {}
    ratio = float(ours.mean() / other.mean())
    fields = {"seconds": f"{ours.mean():.2f}", "other": f"{other.mean():.3f}", "ratio": f"{ratio:.0f}"}
    unit = Bound.point(f"slower than {t.against}", ratio, 1, "at_least")
    m = Magnitude("our multiple", ratio, ratio, ratio, spec.number(t.ratio), None)
    return Evidence(1, (unit,), m, of="criterion"), fields


def evidence_guidance_health(t: GuidanceHealth, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """Per system, the reverse steps per trial whose guidance was zeroed as non-finite (the
    explosions the schedule is claimed to prevent), with a bootstrap CI: none claimed."""
    frame, units, texts = data.frame, [], []
    column, cutoff = "d.guidance_skipped_nonfinite", "d.guidance_phy_cutoff"
    for system in t.systems:
        g = frame[(frame.method == t.method) & (frame.system == system)]
        if column not in g or g[column].notna().sum() < 2:
            continue
        s = summarise(g[column].to_numpy(dtype=float))
        units.append(Bound(_title(system), s.mean, s.ci_low, s.ci_high, 0, "at_most"))
        cut = float(np.nanmean(g[cutoff])) if cutoff in g else float("nan")
        texts.append(f"{_title(system)} {s.mean:.1f} [{s.ci_low:.1f}, {s.ci_high:.1f}] (cutoff {cut:.1f})")
    return Evidence(len(t.systems), tuple(units), of="systems", missing="no guidance diagnostics"), {
        "effects": _listed(texts)
    }


def evidence_integrator_agreement(
    t: IntegratorAgreement, spec: ClaimSpec, data: Inputs
) -> tuple[Evidence, Fields]:
    """Our DP5 step in PyTorch float64 against SciPy's RK45 step (the same Dormand-Prince
    pair, its own tableau and NumPy code) from ``states`` points of each system's initial
    box at the canonical parameters and the sample spacing."""
    from pidm_bench.science.integrators import dp5_step

    try:
        import torch
    except ImportError:
        return Evidence(len(t.systems), of="systems", missing="PyTorch is not installed"), {}
    units, texts = [], []
    for name in t.systems:
        system = get_system(name)
        box = np.array(system.initial_box, dtype=float)
        states = np.random.default_rng(0).uniform(box[:, 0], box[:, 1], (t.states, len(box)))
        p = np.array(system.canonical_params, dtype=float)
        h = system.lyapunov.dt
        ours = dp5_step(
            system.vector_field,
            torch.tensor(states, dtype=torch.float64),
            torch.tensor(p, dtype=torch.float64),
            h,
        ).numpy()
        reference = np.array([_scipy_step(system, x, p, h) for x in states])
        error = float(np.max(np.abs(ours - reference)))
        scale = float(np.max(np.abs(reference)))
        units.append(Bound.point(_title(name), error, spec.number(t.bound), "at_most"))
        texts.append(f"{_title(name)} {error:.1e} (states up to {scale:.0f}: {error / scale:.1e} relative)")
    largest = max(u.value for u in units)
    return Evidence(len(t.systems), tuple(units), of="systems"), {
        "effects": _listed(texts),
        "largest": f"{largest:.1e}",
    }


def _scipy_step(system, x: np.ndarray, p: np.ndarray, h: float) -> np.ndarray:
    """One step of SciPy's RK45 of size ``h``: tolerances so loose the first step is taken."""
    from scipy.integrate import RK45

    solver = RK45(
        lambda _t, y: np.asarray(system.vector_field(y, p)),
        0.0,
        x,
        t_bound=h,
        first_step=h,
        rtol=1e6,
        atol=1e6,
    )
    solver.step()
    return solver.y


def evidence_estimator_error(t: EstimatorError, spec: ClaimSpec, data: Inputs) -> tuple[Evidence, Fields]:
    """The Rosenstein MLE of the truth (records) against the QR largest exponent of the same
    trials (dynamics card), on the spectrum-chaotic test trials of ``split``."""
    units, texts = [], []
    for system, key in t.errors.items():
        card, trials = data.cards.get(system), chaotic_trials(data.cards, system, t.split)
        if card is None or not trials:
            continue
        qr = {
            e.trial: e.exponents[0]
            for e in card.splits[t.split].trials
            if e.exponents and e.exponents[0] is not None
        }
        truth = data.frame[(data.frame.system == system) & (data.frame.split == t.split)].drop_duplicates(
            "trial"
        )
        truth = truth[truth.trial.isin([i for i in trials if i in qr])]
        if len(truth) < 2 or "m.mle_truth" not in truth:
            continue
        ratio, low, high = paired_ratio(
            truth["m.mle_truth"].to_numpy(dtype=float), np.array([qr[i] for i in truth.trial], dtype=float)
        )
        near, far = sorted((abs(low - 1), abs(high - 1)))
        error_low = 0.0 if low <= 1 <= high else near * 100
        error = abs(ratio - 1) * 100
        units.append(Bound(_title(system), error, error_low, far * 100, spec.number(key), "at_most"))
        texts.append(
            f"{_title(system)} (n = {len(truth)}) Rosenstein / QR {ratio:.2f} [{low:.2f}, {high:.2f}]: "
            f"{error:.1f}% error"
        )
    return Evidence(len(t.errors), tuple(units), of="systems", missing="no cards or chaotic trials"), {
        "effects": _listed(texts)
    }


KINDS: dict[str, Gather] = {
    "paired_superiority": evidence_paired_superiority,
    "paired_equivalence": evidence_paired_equivalence,
    "coverage": evidence_coverage,
    "best_crps": evidence_best_crps,
    "significant_count": evidence_significant_count,
    "published_factor": evidence_published_factor,
    "up_to_factor": evidence_up_to_factor,
    "ablation_superiority": evidence_ablation_superiority,
    "ablation_robustness": evidence_ablation_robustness,
    "parameter_mape": evidence_parameter_mape,
    "identification": evidence_identification,
    "parameter_range": evidence_parameter_range,
    "lyapunov_equivalence": evidence_lyapunov_equivalence,
    "lyapunov_collapse": evidence_lyapunov_collapse,
    "strongest_of": evidence_strongest_of,
    "spectrum": evidence_spectrum,
    "chaotic_count": evidence_chaotic_count,
    "stiffness": evidence_stiffness,
    "speed": evidence_speed,
    "cost_ratio": evidence_cost_ratio,
    "guidance_health": evidence_guidance_health,
    "integrator_agreement": evidence_integrator_agreement,
    "estimator_error": evidence_estimator_error,
}
# the kinds that compare RMSE between methods: the budget check redoes them with the
# paper's own PIDM-DP numbers
ACCURACY_KINDS = frozenset(
    {
        "paired_superiority",
        "paired_equivalence",
        "significant_count",
        "published_factor",
        "up_to_factor",
        "strongest_of",
    }
)


# --- the verdict ---------------------------------------------------------------------------


class _Filled(dict):
    """Template fields; one the evidence could not fill shows as a dash."""

    def __missing__(self, key: str) -> str:
        return MISSING_EFFECT


def _uses_paper_method(spec: ClaimSpec) -> bool:
    params = spec.test.model_dump()
    return PAPER_METHOD in {params.get(k) for k in ("a", "b", "method")}


def judge(spec: ClaimSpec, data: Inputs, false_premises: tuple[str, ...] = ()) -> Claim:
    """One claim: its kind's evidence, the rule's decision, the budget check, and the
    verdict's line."""
    evidence, found = KINDS[spec.test.kind](spec.test, spec, data)
    decision = decide(evidence, premise=spec.premise, false_premises=false_premises)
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
    budget = NOT_ACCURACY
    systems = set(getattr(spec.test, "systems", [])) | {getattr(spec.test, "system", None)} - {None}
    on_premise_systems = bool(systems) and systems <= set(PREMISE_SYSTEM_NAMES)
    if spec.test.kind in ACCURACY_KINDS and _uses_paper_method(spec) and on_premise_systems:
        budget = NO_PUBLISHED
    elif spec.test.kind in ACCURACY_KINDS and _uses_paper_method(spec) and data.published is None:
        published = Inputs(data.frame, data.ablation, data.cards, _published_pidm_dp(), data.samples)
        evidence_p, _ = KINDS[spec.test.kind](spec.test, spec, published)
        again = decide(evidence_p, premise=spec.premise, false_premises=false_premises)
        budget = f"{again.label} ({'same' if again.label == decision.label else 'changes'}; {again.rule})"
    return Claim(
        spec.text,
        spec.where,
        spec.test.describe.format_map(fields),
        effect,
        decision.label,
        spec.shown_in,
        decision.reason,
        spec.id,
        decision.rule,
        budget,
    )


def evaluate(
    frame: pd.DataFrame,
    ablation: pd.DataFrame,
    cards: dict[str, DynamicsCard],
    samples: pd.DataFrame | None = None,
) -> list[Claim]:
    """Every claim of the claims file, in its order (premises are judged first, so the
    claims that rest on them know whether they hold); ``samples``: the probabilistic
    sweep's latest records, which the coverage claims read."""
    data = Inputs(frame, ablation, cards, samples=samples)
    specs = load_claims().claims
    judged: dict[str, Claim] = {}
    for spec in sorted(specs, key=lambda s: not s.premise):
        false = tuple(p for p in spec.premises if judged[p].verdict == PREMISE_FALSE)
        judged[spec.id] = judge(spec, data, false)
    return [judged[spec.id] for spec in specs]


def verdict_rows(
    frame: pd.DataFrame,
    ablation: pd.DataFrame,
    cards: dict[str, DynamicsCard],
    samples: pd.DataFrame | None = None,
) -> list[list[str]]:
    """The verdict table's rows, from the latest per-trial records (``frame``), the ablation's,
    the dynamics cards and the probabilistic sweep's records (``samples``)."""
    return [claim.row() for claim in evaluate(frame, ablation, cards, samples)]


def tally(claims: list[Claim]) -> dict[str, int]:
    """How many claims got each grade, in the grades' order (those with none left out)."""
    return {c: n for c in CATEGORIES if (n := sum(claim.verdict == c for claim in claims))}


def tally_text(claims: list[Claim]) -> str:
    """The tally as one sentence: 'holds: 3; contradicted: 15; ...'."""
    return "; ".join(f"{label}: {n}" for label, n in tally(claims).items())

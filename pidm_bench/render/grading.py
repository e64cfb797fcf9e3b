"""The verdict's one decision rule: what a claim's evidence comes to, in graded categories.

A claim is decided on *units* (one per condition, (system, lambda) point or criterion),
each of which supports it, contradicts it, shows no detectable effect, or cannot be tested
here; and, where the paper states a size (a factor, a MAPE, a count), on a *magnitude*: our
estimate with its CI beside the published number. :func:`decide` walks the ladder of
:data:`RULES` and stops at the first rung that applies; the report states the ladder once
(:func:`rule_notes`) and each row names the rung that decided it.

Significance is the paired Wilcoxon test, Holm-adjusted within the claim, at
:data:`~pidm_bench.science.statistics.ALPHA`; the direction of a difference is that of the
ratio of means and of the median paired difference together (they disagree on heavy-tailed
trials: then there is no detectable effect); the size is the paired BCa CI of the ratio. A
claimed match or tie is shown only by equivalence (the CI inside 1 +- margin), never by a
non-significant difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from pidm_bench.science.statistics import ALPHA

# --- the categories, from the paper's point of view ------------------------------------------

HOLDS = "holds"
STRONGER = "holds, stronger than published"
SMALLER = "direction holds, magnitude smaller"
LARGER = "direction holds, magnitude larger"
NO_EFFECT = "not supported (no detectable effect)"
CONTRADICTED = "contradicted"
PREMISE_FALSE = "premise false"
UNTESTABLE = "untestable here"
CATEGORIES = (HOLDS, STRONGER, SMALLER, LARGER, NO_EFFECT, CONTRADICTED, PREMISE_FALSE, UNTESTABLE)

# how each category reads at a glance (the site colours and icons follow it)
TONE = {
    HOLDS: "good",
    STRONGER: "good",
    SMALLER: "partial",
    LARGER: "partial",
    NO_EFFECT: "bad",
    CONTRADICTED: "bad",
    PREMISE_FALSE: "bad",
    UNTESTABLE: "neutral",
}

# --- what one unit found -----------------------------------------------------------------------

SUPPORTS, CONTRADICTS, NULL, OPEN = "supports", "contradicts", "no detectable effect", "untestable"


@dataclass(frozen=True)
class Contrast:
    """A claimed difference: the ratio ``a / b`` of mean RMSE with its CI, the Wilcoxon p
    (Holm-adjusted within the claim; ``None``: judged by the CI alone, where no Wilcoxon
    test could reach ALPHA) and the median paired difference ``a - b`` (``None``: unpaired),
    claimed below 1 (``lower``) or above."""

    label: str
    ratio: float
    low: float
    high: float
    p: float | None
    expect: Literal["lower", "higher"]
    median_shift: float | None = None

    def direction(self) -> Literal["lower", "higher"] | None:
        """The direction both the ratio and the median difference show (None: they disagree)."""
        if math.isnan(self.ratio):  # nothing measured
            return None
        by_ratio = "lower" if self.ratio < 1 else "higher"
        if self.median_shift is not None and self.median_shift != 0:
            by_median = "lower" if self.median_shift < 0 else "higher"
            if by_median != by_ratio:
                return None
        return by_ratio


@dataclass(frozen=True)
class Band:
    """A claimed match or tie: a ratio with its CI, claimed within 1 +- ``margin``."""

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
    wrong side leaves it untestable here."""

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


def outcome(unit: Unit) -> str:
    """What one unit says about the claim.

    * a difference (:class:`Contrast`): supports when significant (p < ALPHA; by the CI
      alone where p is None) in the claimed direction, contradicts when significant the
      other way, otherwise no detectable effect;
    * a match (:class:`Band`): supports when the CI lies within the band, contradicts when
      the CI excludes 1 (a detectable difference), otherwise no detectable effect;
    * a bound (:class:`Bound`): supports when the whole CI satisfies it, contradicts when
      none of it does (untestable if it cannot refute), otherwise no detectable effect.
    """
    if isinstance(unit, Contrast):
        if unit.p is None:
            side = "lower" if unit.high < 1 else "higher" if unit.low > 1 else None
        else:
            side = unit.direction() if unit.p < ALPHA else None
        if side is None:
            return NULL
        return SUPPORTS if side == unit.expect else CONTRADICTS
    if isinstance(unit, Band):
        if unit.low >= 1 - unit.margin and unit.high <= 1 + unit.margin:
            return SUPPORTS
        return CONTRADICTS if unit.low > 1 or unit.high < 1 else NULL
    holds = {"below": lambda x: x < unit.limit, "at_most": lambda x: x <= unit.limit}.get(
        unit.side, lambda x: x >= unit.limit
    )
    if holds(unit.low) and holds(unit.high):
        return SUPPORTS
    if not holds(unit.low) and not holds(unit.high):
        return CONTRADICTS if unit.refutes else OPEN
    return NULL


@dataclass(frozen=True)
class Magnitude:
    """A size the paper states (``published``) beside our estimate and its CI. ``favour``:
    which way is the paper's claim made stronger ('higher': a larger factor; 'lower': a
    smaller error; None: neither, a plain quantity)."""

    label: str
    value: float
    low: float
    high: float
    published: float
    favour: Literal["higher", "lower"] | None


def size(m: Magnitude) -> str:
    """HOLDS when the CI contains the published number, else stronger / smaller / larger."""
    if m.low <= m.published <= m.high:
        return HOLDS
    above = m.low > m.published
    if m.favour is None:
        return LARGER if above else SMALLER
    return STRONGER if above == (m.favour == "higher") else SMALLER


@dataclass(frozen=True)
class Evidence:
    """What a claim is decided on: ``needed`` units (of what: ``of``), those found, the
    number of them that must support it (``required``; None: all), a published size, and
    why units are missing (``missing``)."""

    needed: int
    units: tuple[Unit, ...] = ()
    magnitude: Magnitude | None = None
    of: str = "conditions"
    missing: str = "no records"
    required: int | None = None


@dataclass(frozen=True)
class Decision:
    label: str
    rule: str
    reason: str


# The ladder, in order: (rung, what it says). The report prints it once.
RULES = (
    ("R1", f"{UNTESTABLE}: fewer units measured than the claim needs (no records, or none possible here)"),
    (
        "R2",
        f"{CONTRADICTED}: a unit shows a significant effect the other way (for a premise of other "
        f"claims: {PREMISE_FALSE})",
    ),
    ("R3", f"{UNTESTABLE}: a unit can only be measured as the paper meant it on other hardware"),
    (
        "R4",
        f"{NO_EFFECT}: no unit supports it, or fewer than the claim needs when it claims all of them; "
        f"{SMALLER} when it claims a count and fewer support it",
    ),
    ("R5", f"{PREMISE_FALSE}: a claim this one rests on is a false premise here"),
    (
        "R6",
        f"the published size against our CI: inside, {HOLDS}; beyond it in the claim's favour, "
        f"{STRONGER}; short of it, {SMALLER} ({LARGER} for a size that favours neither side)",
    ),
    ("R7", f"{HOLDS}: every unit supports it"),
)


def rule_notes() -> list[str]:
    """The decision rule as the report states it, once."""
    return [
        "Decision rule (the first rung that applies decides; each row names its rung): "
        + "; ".join(f"{rung} {text}" for rung, text in RULES)
        + ".",
        f"A unit supports a claimed difference when the paired Wilcoxon test, Holm-adjusted within "
        f"the claim, is below {ALPHA:g} and the ratio of means and the median paired difference both "
        "lie on the claimed side; significant the other way, it contradicts; otherwise it shows no "
        "detectable effect. Effect sizes are paired BCa 95% CIs of the ratio of means. A claimed match "
        "or tie supports only by equivalence (the ratio CI inside 1 +- the margin): 'not significantly "
        "different' is never 'consistent'.",
    ]


def decide(evidence: Evidence, *, premise: bool = False, false_premises: tuple[str, ...] = ()) -> Decision:
    """The ladder of :data:`RULES` on ``evidence``. ``premise``: the claim is a premise of
    others (a contradiction reads "premise false"); ``false_premises``: the ids of the
    claims this one rests on that were judged false premises."""
    units, n = evidence.units, len(evidence.units)
    if n == 0 or n < evidence.needed:
        return Decision(
            UNTESTABLE, "R1", f"{evidence.missing}: {n} of {evidence.needed} {evidence.of} measured"
        )
    outcomes = [outcome(u) for u in units]

    def those(kind: str) -> list[str]:
        return [u.label for u, o in zip(units, outcomes, strict=True) if o == kind]

    if against := those(CONTRADICTS):
        label = PREMISE_FALSE if premise else CONTRADICTED
        return Decision(
            label, "R2", f"against the claim on {len(against)} of {n} {evidence.of}: {', '.join(against)}"
        )
    if untestable := those(OPEN):
        return Decision(UNTESTABLE, "R3", f"measurable only on the paper's hardware: {', '.join(untestable)}")
    supported = those(SUPPORTS)
    required = n if evidence.required is None else evidence.required
    if len(supported) < required:
        null = those(NULL)
        if not supported or evidence.required is None:
            return Decision(
                NO_EFFECT,
                "R4",
                f"no detectable effect on {len(null)} of {n} {evidence.of}: {', '.join(null)}",
            )
        return Decision(
            SMALLER, "R4", f"supported on {len(supported)} of {n} {evidence.of}, the paper {required}"
        )
    if false_premises:
        return Decision(
            PREMISE_FALSE,
            "R5",
            f"supported on {len(supported)} of {n} {evidence.of}, but it rests on "
            f"false premises: {', '.join(false_premises)}",
        )
    m = evidence.magnitude
    if m is not None:
        label = size(m)
        where = "inside" if label == HOLDS else "outside"
        return Decision(
            label,
            "R6",
            f"supported on {len(supported)} of {n} {evidence.of}; the published {m.published:g} lies {where} "
            f"{m.label} [{m.low:.3g}, {m.high:.3g}]",
        )
    return Decision(HOLDS, "R7", f"supported on all {n} {evidence.of}")

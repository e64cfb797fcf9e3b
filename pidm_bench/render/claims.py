"""The paper's claims as data (``pidm_bench/reference/claims.json``, beside the paper's
tables): per claim its id, its text as the verdict shows it, where it stands in the paper,
the published numbers it asserts with their source, and the test that decides it (its
kind and parameters), loaded and validated here with pydantic.

Validation goes beyond the types: every test names systems of the suite and published
numbers the claim has; every text template names only fields its kind fills in; and every
published number that the paper's tables hold (``paper_tables.json``) is recomputed from
its cell (or the ratio of two cells) and must equal the claim's value at the paper's
rounding. A claim that drifts from the tables fails to load.
"""

from __future__ import annotations

import json
import string
from functools import cache
from importlib.resources import files
from typing import Annotated, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from pidm_bench.systems import ALL_SYSTEM_NAMES

CLAIMS_FILE = "claims.json"
TABLES_FILE = "paper_tables.json"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Location(_Strict):
    """Where a claim stands in the paper: the abstract, a section or table (by its LaTeX
    label) or a paragraph (by its heading), with a verbatim excerpt of the LaTeX source."""

    part: Literal["abstract", "section", "table", "paragraph"]
    label: str | None = None
    heading: str | None = None
    quote: str | None = None

    @model_validator(mode="after")
    def _named(self) -> Location:
        if self.part == "table" and not (self.label or "").startswith("tab:"):
            raise ValueError("a table is named by its label (tab:...)")
        if self.part == "section" and not (self.label or self.heading):
            raise ValueError("a section is named by its label (sec:...) or its heading")
        if self.part == "paragraph" and not self.heading:
            raise ValueError("a paragraph is named by its heading")
        return self


class Cell(_Strict):
    """A published number's cell in ``paper_tables.json``: ``table``'s row matching ``row``,
    its ``column`` (the mean where the cell is [mean, std]), divided by column ``over`` of
    the same row where the paper states a factor, rounded to ``decimals`` as the text does."""

    table: str
    row: dict[str, str]
    column: str
    over: str | None = None
    decimals: int = Field(ge=0)

    def value(self, tables: dict) -> float:
        spec = tables.get(self.table)
        if not isinstance(spec, dict) or "rows" not in spec:
            raise ValueError(f"no table {self.table!r} in {TABLES_FILE}")
        hits = [r for r in spec["rows"] if all(r.get(k) == v for k, v in self.row.items())]
        if len(hits) != 1:
            raise ValueError(f"{len(hits)} rows of {self.table} match {self.row}")

        def number(column: str) -> float:
            if column not in hits[0]:
                raise ValueError(f"no column {column!r} in {self.table} row {self.row}")
            cell = hits[0][column]
            return float(cell[0] if isinstance(cell, list) else cell)

        x = number(self.column)
        return round(x / number(self.over) if self.over else x, self.decimals)


class Published(_Strict):
    """A number the claim asserts: its value, what it is, where the paper states it (and a
    verbatim excerpt), and its table cell when the tables hold it."""

    value: float
    unit: str = ""
    what: str
    where: str
    quote: str
    cell: Cell | None = None


# --- the tests that decide the claims, one model per kind -----------------------------


class _Test(_Strict):
    """What every kind of test has: the text templates of the verdict's "what we test" and
    "effect" columns (``str.format`` fields: the test's parameters, the claim's published
    numbers by key, ``COMMON`` and the fields the kind fills in, ``FIELDS``)."""

    # units the claim needs, units found, units that support it
    COMMON: ClassVar[frozenset[str]] = frozenset({"n", "found", "supported"})
    FIELDS: ClassVar[frozenset[str]] = frozenset()
    describe: str
    effect: str
    note: str = ""

    def _params(self) -> set[str]:
        return {k for k, v in self.model_dump().items() if isinstance(v, str | int | float)}


class _Conditions(_Test):
    systems: list[str] = Field(min_length=1)
    splits: list[Literal["id", "ood"]] = Field(min_length=1)

    @field_validator("systems")
    @classmethod
    def _known(cls, systems: list[str]) -> list[str]:
        unknown = sorted(set(systems) - set(ALL_SYSTEM_NAMES))
        if unknown:
            raise ValueError(f"unknown systems {unknown} (the suites': {list(ALL_SYSTEM_NAMES)})")
        return systems

    def conditions(self) -> list[tuple[str, str]]:
        return [(s, split) for s in self.systems for split in self.splits]


class Tally(_Strict):
    """Conditions on which a second comparison is only counted (shown, not decisive)."""

    systems: list[str]
    splits: list[Literal["id", "ood"]]


class PairedSuperiority(_Conditions):
    """``a`` significantly more accurate than ``b`` (and than each of ``also_decisive``) on
    every condition (Holm-adjusted Wilcoxon below alpha, the ratio of mean RMSE over common
    trials and the median difference below); ``also_against`` and ``tally_on`` are counted
    in the text, not decided on."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects", "tally", "also_tally", "wide_tally"})
    kind: Literal["paired_superiority"]
    a: str
    b: str
    also_decisive: list[str] = []
    also_against: str | None = None
    tally_on: Tally | None = None


class PairedEquivalence(_Conditions):
    """``a`` and ``b`` claimed alike (the paper reports no significant difference): the
    ratio CI within 1 +- ``margin`` on every condition; a CI that excludes 1 contradicts."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects", "tally"})
    kind: Literal["paired_equivalence"]
    a: str
    b: str
    margin: float = Field(gt=0, lt=1)


class Coverage(_Conditions):
    """``method``'s central ``level``% interval claimed calibrated: on every condition the
    mean coverage over the probabilistic sweep's trials (K samples each), as a ratio to the
    nominal level with its bootstrap CI, within 1 +- ``margin``; a CI that excludes the
    nominal contradicts (below: over-confident; above: under-confident)."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects", "tally"})
    kind: Literal["coverage"]
    method: str
    level: Literal[50, 90]
    margin: float = Field(gt=0, lt=1)


class BestCrps(_Conditions):
    """``method``'s CRPS (its K samples in the probabilistic sweep) the lowest of every
    method not handed the truth: on each condition, over the sweep's trials, paired against
    the best of the others there (the runner-up where ``method`` is best itself), Holm over
    the conditions; the best method of each condition is named."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects", "tally", "best"})
    kind: Literal["best_crps"]
    method: str


class SignificantCount(_Conditions):
    """``a`` against each of ``against`` on every condition, Holm over all the tests: at
    least the published ``count`` (a key of the claim's numbers) significantly in ``a``'s
    favour, none significantly against it."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"favour", "against_count", "null_list"})
    kind: Literal["significant_count"]
    a: str
    against: list[str] = Field(min_length=1)
    count: str


class PublishedFactor(_Test):
    """``a / b`` on one condition significantly above 1 and its CI containing the published
    factor (``contains``, a key of the claim's published numbers)."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"ratio", "low", "high", "p"})
    kind: Literal["published_factor"]
    a: str
    b: str
    system: str
    split: Literal["id", "ood"]
    contains: str


class UpToFactor(_Conditions):
    """``a / b`` significantly above 1 on every condition (Holm) and the CI of the largest
    ratio containing the published "up to" factor."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"largest"})
    kind: Literal["up_to_factor"]
    a: str
    b: str
    contains: str


class AblationSuperiority(_Conditions):
    """Every positive physics weight below the weight-0 run of ``method`` on every system (the
    ablation's records); ``wilcoxon`` False: judged by the CI alone (state why in ``note``)."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"lower", "worst"})
    kind: Literal["ablation_superiority"]
    method: str
    lambdas: list[float] = Field(min_length=1)
    baseline: float
    wilcoxon: bool


class AblationRobustness(_Conditions):
    """The ablation's weights ``robust`` equivalent to ``reference`` (ratio CI within 1 +-
    ``margin``, by the CI alone at N = 5) and ``degrading`` worse than it, per system."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects"})
    kind: Literal["ablation_robustness"]
    method: str
    robust: list[float] = Field(min_length=1)
    reference: float
    degrading: float
    margin: float = Field(gt=0, lt=1)


class ParameterMape(_Test):
    """``method``'s MAPE of one parameter with its bootstrap CI: below the midpoint floor's
    mean, and the CI containing the published MAPE."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"mean", "low", "high", "floor", "other"})
    kind: Literal["parameter_mape"]
    method: str
    system: str
    split: Literal["id", "ood"]
    parameter: str
    compare: str
    contains: str


class Identification(_Conditions):
    """Every parameter ``method`` estimates on every condition: its MAPE significantly below
    the midpoint floor's (paired over trials, Holm over all parameters); against each of
    ``compare`` only counted."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"beats", "worse", "rivals"})
    kind: Literal["identification"]
    method: str
    compare: list[str] = []


class ParameterGroup(_Strict):
    """Parameters the paper puts in one MAPE range: [``low``, ``high``] (keys of the claim's
    published numbers), as (system, parameter) pairs."""

    name: str
    low: str
    high: str
    parameters: list[tuple[str, str]] = Field(min_length=1)


class ParameterRange(_Test):
    """Each listed parameter's MAPE CI within its group's published range."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects"})
    kind: Literal["parameter_range"]
    method: str
    split: Literal["id", "ood"]
    groups: list[ParameterGroup] = Field(min_length=1)


class LyapunovEquivalence(_Conditions):
    """Ratio of the reconstruction's maximal Lyapunov exponent to the truth's, paired over
    the test trials whose Lyapunov spectrum is chaotic (dynamics cards), on each condition
    with enough of them: equivalent if the CI lies within 1 +- ``margin``, different if it
    excludes 1."""

    FIELDS: ClassVar[frozenset[str]] = frozenset(
        {"effects", "within", "below", "above", "undecided", "left_out"}
    )
    kind: Literal["lyapunov_equivalence"]
    method: str
    margin: float = Field(gt=0, lt=1)


class LyapunovCollapse(_Conditions):
    """The same ratio with its CI below ``limit`` on every such condition (collapse)."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects", "left_out"})
    kind: Literal["lyapunov_collapse"]
    method: str
    limit: float = Field(gt=0, lt=1)


class StrongestOf(_Conditions):
    """``method`` against the best (lowest mean RMSE on that condition) of ``against`` on
    each condition, significantly lower everywhere (Holm over the conditions)."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects", "tally"})
    kind: Literal["strongest_of"]
    method: str
    against: list[str] = Field(min_length=1)


class Spectrum(_Test):
    """From the system's dynamics card: at least ``positive`` positive Lyapunov exponents at
    the canonical parameters (``about``: at least one, the count a size beside the published
    one) and at least one test trajectory labelled ``label``."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"positive_found", "spectrum", "labels"})
    kind: Literal["spectrum"]
    system: str
    positive: str
    label: str
    about: bool = False


class ChaoticCount(_Test):
    """From the dynamics cards: at least the published ``count`` of ``systems`` chaotic by
    their spectrum at the canonical parameters."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"chaotic", "labels"})
    kind: Literal["chaotic_count"]
    systems: list[str] = Field(min_length=1)
    count: str


class Stiffness(_Test):
    """From the system's dynamics card, at least the published ``at_least``: the largest
    Jacobian eigenvalue modulus over the test trajectories (``measure`` largest), or the
    smallest of their median stiffness ratios max|Re mu| / min|Re mu| (``measure`` ratio:
    eigenvalues of widely differing magnitudes on every test trajectory)."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"largest", "ratio", "smallest_ratio"})
    kind: Literal["stiffness"]
    system: str
    at_least: str
    measure: Literal["largest", "ratio"] = "largest"


class Speed(_Test):
    """Mean reconstruction seconds per trajectory of ``method`` at most the published
    ``at_most_seconds`` (other hardware than the paper's: it can confirm, never refute) and
    at most ``at_most_ratio`` times ``against``'s."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"seconds", "other", "ratio"})
    kind: Literal["speed"]
    method: str
    against: str
    at_most_seconds: str
    at_most_ratio: float = Field(gt=1)


class CostRatio(_Test):
    """``method``'s seconds per trajectory as a multiple of ``against``'s on the same CPU,
    beside the published multiple ``ratio``."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"seconds", "other", "ratio"})
    kind: Literal["cost_ratio"]
    method: str
    against: str
    ratio: str


class GuidanceHealth(_Test):
    """Reverse steps per trial whose guidance ``method`` zeroed as non-finite, per system:
    none, if its schedule prevents the gradient explosions."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects"})
    kind: Literal["guidance_health"]
    method: str
    systems: list[str] = Field(min_length=1)


class IntegratorAgreement(_Test):
    """Our differentiable DP5 step (PyTorch, float64) against SciPy's RK45 step (NumPy) from
    the same states, per system: the largest absolute difference at most ``bound``."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects", "largest"})
    kind: Literal["integrator_agreement"]
    systems: list[str] = Field(min_length=1)
    bound: str
    states: int = Field(default=64, ge=1)


class EstimatorError(_Test):
    """The Rosenstein MLE of the true test trajectories against their QR (Benettin) largest
    exponent (dynamics cards), paired over the spectrum-chaotic trials: the relative error
    at most the published one, per system (``errors``: system -> key of the claim's numbers)."""

    FIELDS: ClassVar[frozenset[str]] = frozenset({"effects"})
    kind: Literal["estimator_error"]
    errors: dict[str, str] = Field(min_length=1)
    split: Literal["id", "ood"]


TestSpec = Annotated[
    PairedSuperiority
    | PairedEquivalence
    | Coverage
    | BestCrps
    | SignificantCount
    | PublishedFactor
    | UpToFactor
    | AblationSuperiority
    | AblationRobustness
    | ParameterMape
    | Identification
    | ParameterRange
    | LyapunovEquivalence
    | LyapunovCollapse
    | StrongestOf
    | Spectrum
    | ChaoticCount
    | Stiffness
    | Speed
    | CostRatio
    | GuidanceHealth
    | IntegratorAgreement
    | EstimatorError,
    Field(discriminator="kind"),
]
# the parameters of a test that name one of the claim's published numbers
PUBLISHED_KEYS = ("contains", "positive", "at_least", "at_most_seconds", "count", "ratio", "bound")


class ClaimSpec(_Strict):
    """One claim of the paper and the test that decides it."""

    id: str = Field(pattern=r"^[a-z0-9]+(-[a-z0-9]+)*$")
    text: str
    where: str
    locations: list[Location] = Field(min_length=1)
    published: dict[str, Published] = {}
    test: TestSpec
    shown_in: str
    # a premise of other claims (a property of a system): a contradiction reads "premise false"
    premise: bool = False
    # the ids of the premise claims this one rests on
    premises: list[str] = []
    # where the paper contradicts itself on this claim, said where the report meets it
    inconsistency: str = ""

    def number(self, key: str) -> float:
        return self.published[key].value

    @model_validator(mode="after")
    def _consistent(self, info: ValidationInfo) -> ClaimSpec:
        test = self.test
        for key in PUBLISHED_KEYS:
            ref = getattr(test, key, None)
            if ref is not None and ref not in self.published:
                raise ValueError(f"{self.id}: test.{key} names {ref!r}, not one of its published numbers")
        if isinstance(test, PublishedFactor | ParameterMape | Spectrum | Stiffness) and (
            test.system not in ALL_SYSTEM_NAMES
        ):
            raise ValueError(f"{self.id}: unknown system {test.system!r}")
        named = [*getattr(test, "systems", [])] + [
            s for g in getattr(test, "groups", []) for s, _ in g.parameters
        ]
        if unknown := sorted(set(named) - set(ALL_SYSTEM_NAMES)):
            raise ValueError(f"{self.id}: unknown systems {unknown}")
        known = test.COMMON | test.FIELDS | test._params() | set(self.published)
        for name in ("describe", "effect"):
            fields = {f for _, f, _, _ in string.Formatter().parse(getattr(test, name)) if f}
            if fields - known:
                raise ValueError(f"{self.id}: test.{name} uses unknown fields {sorted(fields - known)}")
        tables = (info.context or {}).get("tables")
        if tables is not None:
            for key, number in self.published.items():
                if number.cell is not None:
                    derived = number.cell.value(tables)
                    if derived != number.value:
                        raise ValueError(
                            f"{self.id}: published {key} = {number.value:g}, but its cell in {TABLES_FILE} "
                            f"gives {derived:g}"
                        )
            if isinstance(test, AblationSuperiority):
                swept = tables.get("ablation_lambda", {}).get("lambda_base", [])
                missing = [lam for lam in [*test.lambdas, test.baseline] if lam not in swept]
                if missing:
                    raise ValueError(f"{self.id}: lambdas {missing} are not in the paper's sweep {swept}")
        return self


class Claims(_Strict):
    """The claims file: a description and the claims in the verdict's order."""

    source: str
    claims: list[ClaimSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _unique(self) -> Claims:
        ids = [c.id for c in self.claims]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate claim ids: {sorted({i for i in ids if ids.count(i) > 1})}")
        premises = {c.id for c in self.claims if c.premise}
        for claim in self.claims:
            wrong = sorted(set(claim.premises) - premises)
            if wrong:
                raise ValueError(f"{claim.id}: rests on {wrong}, which are not premise claims of this file")
        return self


def paper_tables() -> dict:
    """The paper's tables as published (``pidm_bench/reference/paper_tables.json``)."""
    return json.loads(files("pidm_bench.reference").joinpath(TABLES_FILE).read_text())


def parse_claims(data: dict, tables: dict | None = None) -> Claims:
    """Validate a claims document; with ``tables``, its published numbers against them."""
    return Claims.model_validate(data, context={"tables": tables})


@cache
def load_claims() -> Claims:
    """The shipped claims (``pidm_bench/reference/claims.json``), checked against the
    shipped tables."""
    data = json.loads(files("pidm_bench.reference").joinpath(CLAIMS_FILE).read_text())
    return parse_claims(data, paper_tables())

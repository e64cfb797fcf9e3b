"""The verdict and the reproduction report's agreement.

The claims are data (pidm_bench/reference/claims.json): the file loads, is checked against
the paper's tables, and every claim in it is evaluated. One rule ladder decides every
claim: each of its rungs is tested on hand-made evidence. Each claim is tested on small
synthetic records built here: its label flips when the evidence flips (a method clearly
better, then clearly worse). Agreement with a published number needs equivalence.
"""

from __future__ import annotations

import copy
import json
import re
from importlib.resources import files
from pathlib import Path
from typing import get_args

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError

from pidm_bench.core.registry import method_names
from pidm_bench.render import grading as g
from pidm_bench.render import verdict as v
from pidm_bench.render.ablation import ablation_label
from pidm_bench.render.claims import TestSpec, load_claims, paper_tables, parse_claims
from pidm_bench.render.reproduction import agreement
from pidm_bench.science.statistics import ALPHA
from pidm_bench.store.dynamics_card import (
    CanonicalEntry,
    DynamicsCard,
    SplitEntry,
    StiffnessEntry,
    TrialEntry,
)
from pidm_bench.systems import SYSTEM_NAMES

REPO = Path(__file__).resolve().parents[1]
ALL = [(s, split) for s in SYSTEM_NAMES for split in ("id", "ood")]
STIFF_HYPER = [(s, split) for s in ("rabinovich_fabrikant", "hyper5d") for split in ("id", "ood")]
SMOOTH = [(s, split) for s in ("lorenz63", "rossler", "lorenz96") for split in ("id", "ood")]
COLUMNS = ["method", "system", "split", "trial", v.SCORE]


# --- synthetic records ----------------------------------------------------------------------


def _noise(scale: float, n: int = 30, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).lognormal(0.0, 0.3, n) * scale


def _jitter(n: int = 30, seed: int = 3) -> np.ndarray:
    """Positive factors of mean 1: a ratio that is ``x`` on average, not on every trial."""
    x = _noise(1.0, n, seed)
    return x / x.mean()


def _frame(scores: dict[str, dict[tuple[str, str], np.ndarray]], **columns: dict) -> pd.DataFrame:
    """Records: method -> (system, split) -> per-trial scores; ``columns``: another column,
    method -> (system, split) -> per-trial values."""
    rows = []
    for method, by_condition in scores.items():
        for (system, split), values in by_condition.items():
            for trial, value in enumerate(values):
                row = {
                    "method": method,
                    "system": system,
                    "split": split,
                    "trial": trial,
                    v.SCORE: float(value),
                }
                for name, by_method in columns.items():
                    if (system, split) in by_method.get(method, {}):
                        row[name] = float(by_method[method][(system, split)][trial])
                rows.append(row)
    return pd.DataFrame(rows) if rows else pd.DataFrame(columns=COLUMNS)


def _each(conditions, scale: float, n: int = 30) -> dict[tuple[str, str], np.ndarray]:
    return {c: _noise(scale, n, seed=i) for i, c in enumerate(conditions)}


def _scaled(base: dict, factor: float, jitter: bool = False) -> dict:
    return {
        c: factor * x * (_jitter(len(x), seed=7 + i) if jitter else 1)
        for i, (c, x) in enumerate(base.items())
    }


EMPTY = pd.DataFrame(columns=COLUMNS)


def _judge(claim_id: str, frame=EMPTY, ablation=EMPTY, cards=None) -> v.Claim:
    spec = next(c for c in load_claims().claims if c.id == claim_id)
    return v.judge(spec, v.Inputs(frame, ablation, cards or {}))


# --- the claims file ------------------------------------------------------------------------


def _claims_data() -> dict:
    return json.loads(files("pidm_bench.reference").joinpath("claims.json").read_text())


def test_the_claims_file_loads_and_every_claim_in_it_is_evaluated():
    claims = load_claims().claims
    assert len(claims) == 40 and len({c.id for c in claims}) == 40
    # every kind of test a claim can name has its evidence function, and each is used
    kinds = {
        get_args(model)[0]
        for model in (a.model_fields["kind"].annotation for a in get_args(get_args(TestSpec)[0]))
    }
    assert kinds == set(v.KINDS) == {c.test.kind for c in claims}
    judged = v.evaluate(EMPTY, EMPTY, {})
    assert [c.id for c in judged] == [c.id for c in claims]
    assert [c.claim for c in judged] == [c.text for c in claims]
    # no records: every claim is untestable, with the reason in place of the effect, except
    # the one about the integrator, which is measured on the code itself
    kinds = {c.id: c.test.kind for c in claims}
    on_records = [c for c in judged if kinds[c.id] != "integrator_agreement"]
    assert {c.verdict for c in on_records} == {g.UNTESTABLE} and len(on_records) == len(judged) - 1
    assert all(c.effect.startswith(v.MISSING_EFFECT) and c.reason for c in on_records)
    rows = v.verdict_rows(EMPTY, EMPTY, {})
    assert len(rows) == len(claims) and all(len(r) == len(v.HEADERS) for r in rows)


def test_the_claims_name_built_in_methods_and_shipped_systems():
    names = set(method_names())
    for claim in load_claims().claims:
        t = claim.test.model_dump()
        named = [t.get(k) for k in ("a", "b", "method", "also_against")]
        named += list(t.get("also_decisive") or []) + (
            t["against"] if isinstance(t.get("against"), list) else []
        )
        named += t["compare"] if isinstance(t.get("compare"), list) else [t.get("compare")]
        named += [t["against"]] if isinstance(t.get("against"), str) else []
        assert {m for m in named if m} <= names, claim.id


def test_published_numbers_are_the_tables_numbers():
    claims = {c.id: c for c in load_claims().claims}
    tables = paper_tables()
    # 15.4 is in the paper (abstract; results, Hyperchaotic system): Pure AI / PIDM-DP on Hyper5D
    # ID, and it is the largest such ratio of the grand summary: "up to"
    factor = claims["up-to-15x-over-unconstrained-diffusion"].published["factor"]
    assert factor.value == 15.4 and factor.cell.row == {"system": "hyper5d", "split": "id"}
    ratios = [r["pure-ai"][0] / r["pidm-dp"][0] for r in tables["grand_summary"]["rows"]]
    assert round(max(ratios), 1) == 15.4
    assert claims["rf-ood-factor-over-enkf"].published["factor"].value == 3.2
    assert claims["rayleigh-number-identified"].published["mape"].value == 5.3
    # a number that drifts from its cell does not load
    data = _claims_data()
    data["claims"][3]["published"]["factor"]["value"] = 15.0
    with pytest.raises(ValidationError, match="gives 15.4"):
        parse_claims(data, tables)
    parse_claims(data)  # without the tables, nothing to check it against


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda c: c[0]["test"].update(systems=["lorenz64"]), "unknown systems"),
        (lambda c: c[0]["test"].update(effect="{effects}; {nothing}"), "unknown fields"),
        (lambda c: c[1]["test"].update(contains="nowhere"), "not one of its published numbers"),
        (lambda c: c[1].update(id=c[0]["id"]), "duplicate claim ids"),
        (lambda c: c[0]["test"].update(kind="vibes"), "kind"),
        (lambda c: c[0]["locations"].append({"part": "table", "label": "grand_summary"}), "tab:"),
        (lambda c: c[5]["test"].update(lambdas=[0.5, 3.0]), "not in the paper's sweep"),
    ],
)
def test_a_wrong_claims_file_does_not_load(edit, message):
    data = copy.deepcopy(_claims_data())
    edit(data["claims"])
    with pytest.raises(ValidationError, match=message):
        parse_claims(data, paper_tables())


def _paper() -> str | None:
    for root in (REPO, REPO.parent):
        path = root / "shared" / "paper" / "pidm-dp.tex"
        if path.is_file():
            return path.read_text()
    return None


def _span(tex: str, start: int, levels: tuple[str, ...]) -> tuple[int, int]:
    """From the last heading of ``levels`` at or before ``start`` to the next one."""
    heading = re.compile(r"\\(" + "|".join(levels) + r")\{")
    begins = [m.start() for m in heading.finditer(tex) if m.start() <= start]
    after = [m.start() for m in heading.finditer(tex, start + 1)]
    return (begins[-1] if begins else 0), (after[0] if after else len(tex))


def test_every_quote_stands_where_the_claim_says_in_the_paper():
    tex = _paper()
    if tex is None:
        pytest.skip("the paper (shared/paper/pidm-dp.tex) is not in this checkout")
    tex = re.sub(r"\s+", " ", tex)
    for claim in load_claims().claims:
        for number in claim.published.values():
            assert re.sub(r"\s+", " ", number.quote) in tex, (claim.id, number.quote)
        for loc in claim.locations:
            quote = re.sub(r"\s+", " ", loc.quote or "")
            if loc.part == "abstract":
                span = (tex.index(r"\begin{abstract}"), tex.index(r"\end{abstract}"))
            elif loc.label:
                at = tex.index(rf"\label{{{loc.label}}}")
                if loc.part == "table":
                    span = (tex.rindex(r"\begin{table", 0, at), tex.index(r"\end{table", at))
                else:
                    level = re.findall(r"\\(section|subsection)\{", tex[:at])[-1]
                    span = _span(tex, at, ("section",) if level == "section" else ("section", "subsection"))
            else:
                at = tex.index(f"{{{loc.heading}}}")
                levels = (
                    ("section", "subsection", "paragraph")
                    if loc.part == "paragraph"
                    else ("section", "subsection")
                )
                span = _span(tex, at, levels)
            assert quote in tex[span[0] : span[1]], (claim.id, loc.part, loc.label or loc.heading, quote)


# --- the rule ladder ------------------------------------------------------------------------


def _better(label="c", p=0.001) -> g.Contrast:
    return g.Contrast(label, 0.5, 0.4, 0.6, p, "lower")


def test_a_difference_supports_only_when_significant_in_the_claimed_direction():
    assert g.outcome(_better()) == g.SUPPORTS
    assert g.outcome(g.Contrast("c", 2.0, 1.5, 2.5, 0.001, "higher")) == g.SUPPORTS
    assert g.outcome(g.Contrast("c", 2.0, 1.5, 2.5, 0.001, "lower")) == g.CONTRADICTS  # the other way
    assert g.outcome(g.Contrast("c", 1.0, 0.9, 1.1, 0.5, "lower")) == g.NULL  # a tie: no effect either way
    assert g.outcome(_better(p=ALPHA)) == g.NULL  # the CI alone is not enough
    assert g.outcome(_better(p=ALPHA * 0.99)) == g.SUPPORTS
    assert g.outcome(_better(p=None)) == g.SUPPORTS  # judged by the CI alone where the claim says so
    assert g.outcome(g.Contrast("c", 1.02, 0.96, 1.14, None, "lower")) == g.NULL  # a non-significant 1.02
    assert g.outcome(g.Contrast("c", np.nan, np.nan, np.nan, np.nan, "lower")) == g.NULL
    # significant, the ratio of means below 1 but the median difference above 0 (heavy tails)
    assert g.outcome(g.Contrast("c", 0.8, 0.6, 1.1, 0.001, "lower", median_shift=0.2)) == g.NULL
    assert g.outcome(g.Contrast("c", 0.8, 0.6, 1.1, 0.001, "lower", median_shift=-0.2)) == g.SUPPORTS


def test_a_match_and_a_bound_have_three_outcomes():
    assert g.outcome(g.Band("m", 1.0, 0.9, 1.1, 0.25)) == g.SUPPORTS
    assert g.outcome(g.Band("m", 0.6, 0.5, 0.7, 0.25)) == g.CONTRADICTS  # below the truth
    assert g.outcome(g.Band("m", 1.6, 1.5, 1.7, 0.25)) == g.CONTRADICTS  # above it
    assert g.outcome(g.Band("m", 1.2, 0.9, 1.6, 0.25)) == g.NULL
    assert g.outcome(g.Bound("b", 3.0, 2.0, 4.0, 5.0, "below")) == g.SUPPORTS
    assert g.outcome(g.Bound("b", 6.0, 5.0, 7.0, 5.0, "below")) == g.CONTRADICTS
    assert g.outcome(g.Bound("b", 5.0, 4.0, 6.0, 5.0, "below")) == g.NULL
    assert g.outcome(g.Bound.point("b", 5.0, 5.0, "at_most")) == g.SUPPORTS
    assert g.outcome(g.Bound.point("b", 5.0, 5.0, "at_least")) == g.SUPPORTS
    assert g.outcome(g.Bound.point("b", 4.0, 5.0, "at_least")) == g.CONTRADICTS
    assert g.outcome(g.Bound.point("b", 6.0, 5.0, "at_most", refutes=False)) == g.OPEN


def test_a_published_size_grades_a_supported_claim():
    assert g.size(g.Magnitude("m", 3.0, 2.5, 3.5, 3.2, "higher")) == g.HOLDS
    assert g.size(g.Magnitude("m", 6.0, 5.0, 7.0, 3.2, "higher")) == g.STRONGER
    assert g.size(g.Magnitude("m", 1.5, 1.2, 1.8, 3.2, "higher")) == g.SMALLER
    assert g.size(g.Magnitude("m", 2.8, 2.1, 3.8, 5.3, "lower")) == g.STRONGER  # a smaller error
    assert g.size(g.Magnitude("m", 6, 6, 6, 13, None)) == g.SMALLER
    assert g.size(g.Magnitude("m", 20, 20, 20, 13, None)) == g.LARGER


def test_the_ladder_takes_the_first_rung_that_applies():
    ok, tie = _better("RF id"), g.Band("H5D id", 1.2, 0.9, 1.6, 0.25)
    worse = g.Contrast("L63 id", 2.0, 1.5, 2.5, 0.001, "lower")
    inside, outside = (
        g.Magnitude("m", 0.5, 0.4, 0.6, 0.5, "higher"),
        g.Magnitude("m", 0.5, 0.4, 0.6, 3.2, "higher"),
    )
    hardware = g.Bound.point("s", 6.0, 3.0, "at_most", refutes=False)
    # R1: none, or fewer than the claim needs
    assert g.decide(g.Evidence(2)).label == g.UNTESTABLE
    d = g.decide(g.Evidence(2, (ok,), missing="no paired records"))
    assert (d.label, d.rule, d.reason) == (
        g.UNTESTABLE,
        "R1",
        "no paired records: 1 of 2 conditions measured",
    )
    # R2: a contradiction, whatever else; for a premise it reads "premise false"
    d = g.decide(g.Evidence(3, (ok, tie, worse), outside))
    assert (d.label, d.rule) == (g.CONTRADICTED, "R2") and d.reason.endswith("1 of 3 conditions: L63 id")
    assert g.decide(g.Evidence(1, (worse,)), premise=True).label == g.PREMISE_FALSE
    # R3: measurable only on other hardware
    assert g.decide(g.Evidence(2, (ok, hardware))).rule == "R3"
    # R4: no detectable effect on a unit the claim needs
    d = g.decide(g.Evidence(2, (ok, tie), inside))
    assert (d.label, d.rule) == (g.NO_EFFECT, "R4") and d.reason.endswith("1 of 2 conditions: H5D id")
    # ... or a claimed count not reached
    d = g.decide(g.Evidence(3, (ok, ok, tie), required=3))
    assert d.label == g.SMALLER and "supported on 2 of 3" in d.reason
    assert g.decide(g.Evidence(2, (tie, tie), required=2)).label == g.NO_EFFECT
    # R5: supported, but on false premises
    d = g.decide(g.Evidence(1, (ok,)), false_premises=("x-is-stiff",))
    assert (d.label, d.rule) == (g.PREMISE_FALSE, "R5") and "x-is-stiff" in d.reason
    # R6: the size
    assert g.decide(g.Evidence(1, (ok,), outside)).label == g.SMALLER
    assert g.decide(g.Evidence(1, (ok,), inside)) == g.Decision(
        g.HOLDS, "R6", "supported on 1 of 1 conditions; the published 0.5 lies inside m [0.4, 0.6]"
    )
    # R7
    assert g.decide(g.Evidence(2, (ok, ok))) == g.Decision(g.HOLDS, "R7", "supported on all 2 conditions")


def test_the_rule_is_stated_once_with_every_rung_and_category():
    text = " ".join(g.rule_notes())
    assert all(f"{rung} " in text for rung, _ in g.RULES)
    assert all(category in text for category in g.CATEGORIES)


def test_a_clearly_better_method_is_better_and_a_tie_is_a_tie():
    base = _noise(1.0)
    frame = _frame({"a": {("lorenz63", "id"): 0.5 * base}, "b": {("lorenz63", "id"): base}})
    p = v.paired(frame, "a", "b", "lorenz63", "id")
    assert p.ratio == pytest.approx(0.5) and p.high < 1 and v._better(p)
    tie = _frame({"a": {("lorenz63", "id"): base * _jitter(seed=1)}, "b": {("lorenz63", "id"): base}})
    q = v.paired(tie, "a", "b", "lorenz63", "id")
    assert q.low < 1 < q.high and not v._better(q) and not v._worse(q)


# --- every claim, on synthetic records --------------------------------------------------------


def test_the_stiff_and_hyperchaotic_claim_needs_every_condition():
    enkf = _each(STIFF_HYPER, 1.0)
    better = _scaled(enkf, 0.5)
    claim = _judge(
        "outperforms-enkf-stiff-hyperchaotic", _frame({"pidm-dp": better, "enkf": enkf, "enkf-aug": enkf})
    )
    assert claim.verdict == g.HOLDS and "against enkf-aug (the code's EnKF): better on 4" in claim.test
    worse = dict(better)
    worse[STIFF_HYPER[0]] = 2.0 * enkf[STIFF_HYPER[0]]
    claim = _judge(
        "outperforms-enkf-stiff-hyperchaotic", _frame({"pidm-dp": worse, "enkf": enkf, "enkf-aug": enkf})
    )
    assert claim.verdict == g.CONTRADICTED and "worse on 1" in claim.effect
    missing = {c: x for c, x in better.items() if c != STIFF_HYPER[0]}
    claim = _judge("outperforms-enkf-stiff-hyperchaotic", _frame({"pidm-dp": missing, "enkf": enkf}))
    assert claim.verdict == g.UNTESTABLE and "3 of 4" in claim.reason


def test_the_enkf_leads_on_the_smooth_systems_or_not():
    pidm = _each(SMOOTH, 1.0)
    assert (
        _judge("enkf-ahead-on-smooth-systems", _frame({"enkf": _scaled(pidm, 0.5), "pidm-dp": pidm})).verdict
        == g.HOLDS
    )
    claim = _judge("enkf-ahead-on-smooth-systems", _frame({"enkf": _scaled(pidm, 2.0), "pidm-dp": pidm}))
    assert claim.verdict == g.CONTRADICTED and claim.effect.endswith(
        "enkf better on 0, worse on 6, tied on 0 of 6"
    )


def test_the_physics_constraint_is_necessary_where_it_helps_on_rf_and_hyper5d():
    pure = _each(ALL, 1.0)
    helps = {c: x * (0.5 if c in STIFF_HYPER else 1.0) for c, x in pure.items()}
    claim = _judge("physics-constraint-necessary", _frame({"pidm-dp": helps, "pure-ai": pure}))
    assert claim.verdict == g.HOLDS
    # the 10 conditions are only counted: better on the 4, tied (identical) on the other 6
    assert "on all 10 conditions pidm-dp is better on 4, worse on 0, tied on 6 of 10" in claim.test
    tie = {c: x * _jitter(seed=i) for i, (c, x) in enumerate(pure.items())}
    assert (
        _judge("physics-constraint-necessary", _frame({"pidm-dp": tie, "pure-ai": pure})).verdict
        == g.NO_EFFECT
    )


def test_a_published_factor_must_lie_in_the_ratio_ci():
    rf = ("rabinovich_fabrikant", "ood")
    pidm = _noise(0.1)
    frame = _frame({"enkf": {rf: 3.2 * pidm * _jitter()}, "pidm-dp": {rf: pidm}})
    claim = _judge("rf-ood-factor-over-enkf", frame)
    assert claim.verdict == g.HOLDS and "published 3.2" in claim.test and "Wilcoxon p = " in claim.effect
    frame = _frame({"enkf": {rf: 1.5 * pidm * _jitter()}, "pidm-dp": {rf: pidm}})
    claim = _judge("rf-ood-factor-over-enkf", frame)
    assert claim.verdict == g.SMALLER and "published 3.2 lies outside" in claim.reason
    frame = _frame({"enkf": {rf: 8.0 * pidm * _jitter()}, "pidm-dp": {rf: pidm}})
    assert _judge("rf-ood-factor-over-enkf", frame).verdict == g.STRONGER
    frame = _frame({"enkf": {rf: 0.5 * pidm}, "pidm-dp": {rf: pidm}})  # the EnKF better
    assert _judge("rf-ood-factor-over-enkf", frame).verdict == g.CONTRADICTED
    assert _judge("rf-ood-factor-over-enkf", _frame({"pidm-dp": {rf: pidm}})).verdict == g.UNTESTABLE


def test_up_to_15x_needs_every_condition_and_the_largest_ratio_at_the_published_factor():
    pidm = _each(ALL, 1.0)
    prior = {c: x * (15.4 * _jitter(seed=5) if c == ("hyper5d", "id") else 2.0) for c, x in pidm.items()}
    claim = _judge("up-to-15x-over-unconstrained-diffusion", _frame({"ddpm-prior": prior, "pidm-dp": pidm}))
    assert claim.verdict == g.HOLDS and claim.effect.startswith("largest Hyper5D (5D) ID ")
    assert claim.effect.endswith("pidm-dp better on 10 of 10 conditions")
    small = {c: 2.0 * x for c, x in pidm.items()}  # better everywhere, but only 2x
    claim = _judge("up-to-15x-over-unconstrained-diffusion", _frame({"ddpm-prior": small, "pidm-dp": pidm}))
    assert claim.verdict == g.SMALLER and "published 15.4" in claim.reason
    worse = dict(prior)
    worse[("lorenz63", "id")] = 0.5 * pidm[("lorenz63", "id")]
    claim = _judge("up-to-15x-over-unconstrained-diffusion", _frame({"ddpm-prior": worse, "pidm-dp": pidm}))
    assert claim.verdict == g.CONTRADICTED and "against the claim on 1 of 10" in claim.reason


def _ablation(factor: dict[float, float], n: int = 5) -> pd.DataFrame:
    zero = {(s, "id"): _noise(1.0, n, seed=i) for i, s in enumerate(SYSTEM_NAMES)}
    scores = {ablation_label("pidm-dp", 0.0): zero}
    for lam, f in factor.items():
        scores[ablation_label("pidm-dp", lam)] = {c: f * x * _jitter(n, seed=11) for c, x in zero.items()}
    return _frame(scores)


def test_any_positive_physics_weight_helps_or_one_does_not():
    claim = _judge(
        "any-positive-physics-weight-helps", ablation=_ablation({0.5: 0.3, 1.0: 0.3, 2.0: 0.3, 5.0: 0.3})
    )
    assert claim.verdict == g.HOLDS and claim.effect.startswith(
        "lower at 20 of 20 (system, lambda) points, CI below 1 at 20"
    )
    claim = _judge(
        "any-positive-physics-weight-helps", ablation=_ablation({0.5: 0.3, 1.0: 0.3, 2.0: 3.0, 5.0: 0.3})
    )
    assert claim.verdict == g.CONTRADICTED and "lambda = 2: 3." in claim.effect
    # a ratio just above 1 that the CI does not separate from 1 is no effect, not a contradiction
    claim = _judge(
        "any-positive-physics-weight-helps", ablation=_ablation({0.5: 0.3, 1.0: 0.3, 2.0: 1.02, 5.0: 0.3})
    )
    assert claim.verdict == g.NO_EFFECT and claim.reason.endswith("lambda = 2")
    # a partial sweep cannot decide the claim about every weight
    partial = _judge("any-positive-physics-weight-helps", ablation=_ablation({0.5: 0.3}))
    assert partial.verdict == g.UNTESTABLE and "5 of 20" in partial.reason


def _sysid(mape: float, floor: float = 14.0) -> pd.DataFrame:
    c = ("lorenz63", "id")
    values = mape * _jitter(seed=2)
    return _frame(
        {"pidm-dp": {c: _noise(1.0)}, "enkf-aug": {c: _noise(1.0)}},
        **{
            "m.mape.rho": {"pidm-dp": {c: values}, "enkf-aug": {c: np.full(30, 1.2)}},
            "m.mape_midpoint.rho": {"pidm-dp": {c: np.full(30, floor)}},
        },
    )


def test_the_rayleigh_number_at_the_published_mape_or_not():
    claim = _judge("rayleigh-number-identified", _sysid(5.3))
    assert claim.verdict == g.HOLDS and "midpoint floor (14.0%) and enkf-aug (1.2%)" in claim.test
    assert _judge("rayleigh-number-identified", _sysid(2.0)).verdict == g.STRONGER  # better than the paper's
    assert _judge("rayleigh-number-identified", _sysid(9.0)).verdict == g.SMALLER  # below the floor, not 5.3
    claim = _judge("rayleigh-number-identified", _sysid(20.0))  # worse than the floor
    assert claim.verdict == g.CONTRADICTED and "midpoint floor" in claim.reason


def _mle(method: str, factor: float, truth: float = 0.5, conditions=ALL) -> pd.DataFrame:
    rec = {c: truth * factor * _jitter(seed=i) for i, c in enumerate(conditions)}
    exact = {c: np.full(30, truth) for c in conditions}
    interp = {c: truth * 0.7 * _jitter(seed=20 + i) for i, c in enumerate(conditions)}
    return _frame(
        {method: _each(conditions, 1.0), "linear-interp": _each(conditions, 1.0)},
        **{
            "m.mle_reconstruction": {method: rec, "linear-interp": interp},
            "m.mle_truth": {method: exact, "linear-interp": exact},
        },
    )


def _chaotic_cards(chaotic: int = 30) -> dict[str, DynamicsCard]:
    """Cards whose test trials 0 .. chaotic-1 are chaotic by the spectrum, the rest periodic."""
    stiff = StiffnessEntry.model_construct(radius_max=1.0, ratio_median=1.0, radius_median=1.0, ratio_max=1.0)
    trials = [
        TrialEntry.model_construct(trial=i, label="chaotic" if i < chaotic else "periodic", stiffness=stiff)
        for i in range(30)
    ]
    split = SplitEntry.model_construct(label_counts={}, trials=trials)
    return {s: DynamicsCard.model_construct(splits={"id": split, "ood": split}) for s in SYSTEM_NAMES}


def test_the_lyapunov_exponent_is_preserved_or_not():
    cards = _chaotic_cards()
    claim = _judge("lyapunov-exponent-preserved", _mle("pidm-dp", 1.0), cards=cards)
    assert claim.verdict == g.HOLDS and "on the 10 conditions with at least 5" in claim.test
    assert "linear-interp 0.7" in claim.effect  # the reference beside every condition
    claim = _judge("lyapunov-exponent-preserved", _mle("pidm-dp", 0.5), cards=cards)
    assert claim.verdict == g.CONTRADICTED
    assert claim.effect.endswith(
        "within the margin on 0, below the truth on 10, above it on 0, undecided on 0"
    )
    claim = _judge("lyapunov-exponent-preserved", _mle("pidm-dp", 2.0), cards=cards)
    assert claim.effect.endswith("below the truth on 0, above it on 10, undecided on 0")
    # conditions without enough spectrum-chaotic trials are left out, and said so
    claim = _judge("lyapunov-exponent-preserved", _mle("pidm-dp", 1.0), cards=_chaotic_cards(chaotic=4))
    assert claim.verdict == g.UNTESTABLE and "Lorenz (3D) ID (4 chaotic trials)" in claim.test
    assert _judge("lyapunov-exponent-preserved", _mle("pidm-dp", 1.0)).verdict == g.UNTESTABLE  # no cards


def test_only_the_spectrum_chaotic_trials_count():
    frame = _mle("pidm-dp", 1.0)
    # ruin the reconstruction's exponent on the periodic trials 10..29: it must not matter
    ours = frame.method == "pidm-dp"
    frame.loc[ours & (frame.trial < 10), "m.mle_reconstruction"] = 0.5 * (1 + 0.01 * frame.trial)
    frame.loc[ours & (frame.trial >= 10), "m.mle_reconstruction"] = 0.0
    claim = _judge("lyapunov-exponent-preserved", frame, cards=_chaotic_cards(chaotic=10))
    assert claim.verdict == g.HOLDS and "(n = 10)" in claim.effect


def test_the_unconstrained_model_collapses_or_not():
    cards = _chaotic_cards()
    claim = _judge("unconstrained-lyapunov-collapse", _mle("ddpm-prior", 0.1), cards=cards)
    assert claim.verdict == g.HOLDS and claim.effect.endswith("collapsed on 10 of 10")
    claim = _judge("unconstrained-lyapunov-collapse", _mle("ddpm-prior", 1.0), cards=cards)
    assert claim.verdict == g.CONTRADICTED and claim.effect.endswith("collapsed on 0 of 10")
    # the method missing on a condition: fewer conditions measured, but those it has decide
    frame = _mle("ddpm-prior", 0.1)
    frame = frame[~((frame.method == "ddpm-prior") & (frame.system == "lorenz63"))]
    assert _judge("unconstrained-lyapunov-collapse", frame, cards=cards).effect.endswith(
        "collapsed on 8 of 8"
    )


def test_pidm_dp_against_the_strongest_learned_baseline_on_each_condition():
    gru = _each(ALL, 1.0)
    learned = {"gru-ode": gru, "csdi": _scaled(gru, 50.0), "esn": _scaled(gru, 30.0)}
    claim = _judge("lowest-rmse-against-learned-baselines", _frame({"pidm-dp": _scaled(gru, 0.5), **learned}))
    assert claim.verdict == g.HOLDS and claim.effect.startswith(
        "significantly lower on 10 of 10: Lorenz (3D) ID vs gru-ode 0.50"
    )
    claim = _judge("lowest-rmse-against-learned-baselines", _frame({"pidm-dp": _scaled(gru, 2.0), **learned}))
    assert claim.verdict == g.CONTRADICTED and claim.effect.startswith("significantly lower on 0 of 10")


def test_pidm_dp_against_the_strongest_baseline_without_the_parameters():
    enks = _each(ALL, 1.0)
    others = {"enks-aug": enks, "enkf-aug": _scaled(enks, 3.0)}
    claim = _judge("alternative-to-ensemble-assimilation", _frame({"pidm-dp": _scaled(enks, 0.5), **others}))
    assert claim.verdict == g.HOLDS and "Lorenz (3D) ID vs enks-aug 0.50" in claim.effect
    # the strongest is chosen per condition: enkf-aug where it is the better one
    mixed = {
        "enks-aug": enks,
        "enkf-aug": {c: x * (0.5 if c[0] == "lorenz96" else 3.0) for c, x in enks.items()},
    }
    claim = _judge("alternative-to-ensemble-assimilation", _frame({"pidm-dp": _scaled(enks, 0.5), **mixed}))
    assert "Lorenz-96 (20D) ID vs enkf-aug" in claim.effect and "Lorenz (3D) ID vs enks-aug" in claim.effect
    # better than the augmented filter, worse than the stronger smoother: contradicted
    claim = _judge("alternative-to-ensemble-assimilation", _frame({"pidm-dp": _scaled(enks, 2.0), **others}))
    assert claim.verdict == g.CONTRADICTED and claim.effect.endswith(
        "pidm-dp better on 0, worse on 10, tied on 0 of 10"
    )


def _card(
    n_positive: int | None, labels: dict[str, int], radius: float = 12.0, ratio: float = 3.7
) -> DynamicsCard:
    stiff = StiffnessEntry.model_construct(
        radius_max=radius, ratio_median=ratio, radius_median=1.0, ratio_max=9.0
    )
    label = "hyperchaotic" if (n_positive or 0) > 1 else "chaotic" if n_positive else "periodic"
    split = SplitEntry.model_construct(
        label_counts={"hyperchaotic": 0, "chaotic": 0, "periodic": 0, **labels},
        trials=[TrialEntry.model_construct(trial=0, label=label, stiffness=stiff)],
    )
    canonical = CanonicalEntry.model_construct(
        n_positive=n_positive, label=label, exponents=[0.3, 0.1, -0.001, None]
    )
    return DynamicsCard.model_construct(canonical=canonical, splits={"id": split, "ood": split})


def test_the_hyperchaotic_premise_is_read_from_the_spectrum():
    periodic = {"hyper5d": _card(0, {"periodic": 30})}
    claim = _judge("hyper5d-is-hyperchaotic", cards=periodic)
    assert claim.verdict == g.PREMISE_FALSE and claim.effect.startswith("canonical: 0 positive exponents")
    hyper = {"hyper5d": _card(2, {"hyperchaotic": 30})}
    claim = _judge("hyper5d-is-hyperchaotic", cards=hyper)
    assert claim.verdict == g.HOLDS and claim.effect.endswith("id: hyperchaotic 30; ood: hyperchaotic 30")
    assert _judge("hyper5d-is-hyperchaotic").verdict == g.UNTESTABLE
    assert (
        _judge("hyper5d-is-hyperchaotic", cards={"hyper5d": _card(None, {"periodic": 30})}).verdict
        == g.UNTESTABLE
    )


def test_the_stiffness_premise_is_read_from_the_jacobian():
    claim = _judge(
        "rabinovich-fabrikant-is-stiff", cards={"rabinovich_fabrikant": _card(1, {}, radius=1500.0)}
    )
    assert claim.verdict == g.HOLDS and claim.effect.startswith("largest eigenvalue modulus 1500.0")
    claim = _judge("rabinovich-fabrikant-is-stiff", cards={"rabinovich_fabrikant": _card(1, {}, radius=12.0)})
    assert claim.verdict == g.PREMISE_FALSE and "median stiffness ratio 3.7" in claim.effect
    no_card = _judge("rabinovich-fabrikant-is-stiff")
    assert no_card.verdict == g.UNTESTABLE and "has not been rendered" in no_card.effect


def test_the_premise_suites_stiffness_is_the_eigenvalue_ratio_not_the_modulus():
    """Hindmarsh-Rose's premise is eigenvalues of widely differing magnitudes (the paper's
    definition), on every test trajectory: a large modulus alone does not make it stiff."""
    stiff = _judge(
        "hindmarsh-rose-is-stiff", cards={"hindmarsh_rose": _card(1, {}, radius=64.0, ratio=150.0)}
    )
    assert stiff.verdict == g.HOLDS and stiff.effect.startswith("smallest per-trajectory median ratio 150.0")
    fast = _judge("hindmarsh-rose-is-stiff", cards={"hindmarsh_rose": _card(1, {}, radius=5000.0, ratio=3.7)})
    assert fast.verdict == g.PREMISE_FALSE


PREMISE_STIFF_HYPER = [(s, split) for s in ("hyper_rossler", "hindmarsh_rose") for split in ("id", "ood")]
PREMISE_CARDS = {
    "hyper_rossler": _card(2, {"hyperchaotic": 30}),
    "hindmarsh_rose": _card(1, {"chaotic": 30}, ratio=150.0),
}


def test_the_enkf_claim_is_asked_again_where_its_premises_hold():
    """The premise-true rows read the premise systems' records only, rest on their own
    premises (a false one reads "premise false"), and have no paper numbers to budget."""
    enkf = _each(PREMISE_STIFF_HYPER, 2.0)
    paper_systems = _each(STIFF_HYPER, 2.0)
    better = _frame({"pidm-dp": _scaled(enkf, 0.5), "enkf": enkf, "enkf-aug": enkf})
    claim = _judge("premise-true-outperforms-enkf", better, cards=PREMISE_CARDS)
    assert claim.verdict == g.HOLDS and claim.budget == v.NO_PUBLISHED
    # the paper's own stiff and hyperchaotic systems do not count here
    elsewhere = _frame({"pidm-dp": _scaled(paper_systems, 0.5), "enkf": paper_systems})
    assert _judge("premise-true-outperforms-enkf", elsewhere, cards=PREMISE_CARDS).verdict == g.UNTESTABLE
    worse = _frame({"pidm-dp": _scaled(enkf, 2.0), "enkf": enkf, "enkf-aug": enkf})
    assert _judge("premise-true-outperforms-enkf", worse, cards=PREMISE_CARDS).verdict == g.CONTRADICTED
    periodic = {**PREMISE_CARDS, "hyper_rossler": _card(0, {"periodic": 30})}
    # premises are judged first; a supported claim on a false premise reads so (rung R5)
    judged = {c.id: c for c in v.evaluate(better, EMPTY, periodic)}
    assert judged["hyper-rossler-is-hyperchaotic"].verdict == g.PREMISE_FALSE
    assert judged["premise-true-outperforms-enkf"].verdict == g.PREMISE_FALSE
    smoother = _frame({"pidm-dp": _scaled(enkf, 2.0), "enks-aug": enkf})
    assert _judge("premise-true-outperforms-ensemble-smoother", smoother, cards=PREMISE_CARDS).verdict == (
        g.CONTRADICTED
    )


def _timed(pidm: float, enkf: float) -> pd.DataFrame:
    c = ("lorenz63", "id")
    return _frame(
        {"pidm-dp": {c: _noise(1.0)}, "enkf": {c: _noise(1.0)}},
        **{"t.reconstruct_seconds": {"pidm-dp": {c: np.full(30, pidm)}, "enkf": {c: np.full(30, enkf)}}},
    )


def test_the_speed_estimate_is_confirmed_refuted_or_left_open():
    assert _judge("strided-sampler-speed", _timed(2.0, 0.5)).verdict == g.HOLDS
    claim = _judge("strided-sampler-speed", _timed(1.11, 0.039))
    assert (
        claim.verdict == g.CONTRADICTED
        and claim.effect == "pidm-dp 1.11 s, enkf 0.039 s per trajectory: 28x the EnKF's time"
    )
    # slower than 3 s on our CPU but within 10x of the EnKF: the GPU estimate is not refuted
    assert _judge("strided-sampler-speed", _timed(5.0, 1.0)).verdict == g.UNTESTABLE


def test_agreement_with_a_published_number_needs_equivalence_not_a_large_p():
    ours = pd.Series({"rmse_mean": 4.3, "rmse_std": 0.3, "n": 30})
    assert agreement(ours, 4.28, 0.2, 30)[2] == "agrees"
    wide = pd.Series({"rmse_mean": 4.3, "rmse_std": 3.0, "n": 30})
    assert agreement(wide, 4.28, 3.0, 10)[2] == "cannot tell"  # the Welch p is large, yet no agreement
    # equivalent within the margin, yet the CI excludes 1: a small real difference, said so
    close = pd.Series({"rmse_mean": 4.6, "rmse_std": 0.2, "n": 30})
    assert agreement(close, 4.28, 0.2, 30)[2] == "within 25%, differs"
    far = pd.Series({"rmse_mean": 8.0, "rmse_std": 0.3, "n": 30})
    assert agreement(far, 4.28, 0.2, 30)[2] == "differs"
    assert agreement(None, 4.28, 0.2, 30)[2] == "cannot tell"
    assert agreement(ours, 4.28, 0.2, 30)[1] == "< 0.001"  # a p-value is never printed as 0


# --- the claims added for the graded verdict (issue 26) ----------------------------------------


def test_a_claimed_tie_holds_only_by_equivalence():
    h5d = [("hyper5d", "id"), ("hyper5d", "ood")]
    enkf = _each(h5d, 1.0)
    # the same RMSE up to noise of either sign: no significant difference, the CI tight around 1
    same = {c: x * (1 + 0.01 * (_jitter(seed=i) - 1)) for i, (c, x) in enumerate(enkf.items())}
    assert _judge("hyper5d-enkf-not-significant", _frame({"pidm-dp": same, "enkf": enkf})).verdict == g.HOLDS
    # a noisy tie (wide CI across 1) is not shown equal; a clear difference contradicts
    wide = [np.random.default_rng(40 + i).lognormal(0, 1, 30) for i in range(2)]
    # the same mean RMSE, trial by trial far apart: the ratio is 1 and its CI wide
    noisy = {c: x * w * x.sum() / (x * w).sum() for (c, x), w in zip(enkf.items(), wide, strict=True)}
    assert (
        _judge("hyper5d-enkf-not-significant", _frame({"pidm-dp": noisy, "enkf": enkf})).verdict
        == g.NO_EFFECT
    )
    claim = _judge("hyper5d-enkf-not-significant", _frame({"pidm-dp": _scaled(enkf, 2.0), "enkf": enkf}))
    assert claim.verdict == g.CONTRADICTED
    # a small but significant difference (inside the 25% margin) contradicts a claimed tie too
    near = {c: x * 0.9 * (1 + 0.01 * _jitter(seed=i)) for i, (c, x) in enumerate(enkf.items())}
    claim = _judge("hyper5d-enkf-not-significant", _frame({"pidm-dp": near, "enkf": enkf}))
    assert claim.verdict == g.CONTRADICTED and "0.91 [0.91, 0.91]" in claim.effect


def test_the_count_of_significant_tests_against_the_state_of_the_art():
    pidm = _each(ALL, 1.0)
    rivals = {m: _scaled(pidm, 2.0) for m in ("csdi", "gru-ode", "esn")}
    claim = _judge("soa-29-of-30-wilcoxon-significant", _frame({"pidm-dp": pidm, **rivals}))
    assert claim.verdict == g.HOLDS and claim.effect.startswith("significant in pidm-dp's favour on 30 of 30")
    # 28 of 30 in favour and 2 ties: fewer than the paper's 29
    tied = dict(rivals)
    tied["gru-ode"] = {c: x * (_jitter(seed=9) if c[0] == "lorenz63" else 2.0) for c, x in pidm.items()}
    claim = _judge("soa-29-of-30-wilcoxon-significant", _frame({"pidm-dp": pidm, **tied}))
    assert (
        claim.verdict == g.SMALLER and "Lorenz (3D) ID vs gru-ode, Lorenz (3D) OOD vs gru-ode" in claim.effect
    )
    worse = dict(rivals)
    worse["esn"] = _scaled(pidm, 0.5)
    assert (
        _judge("soa-29-of-30-wilcoxon-significant", _frame({"pidm-dp": pidm, **worse})).verdict
        == g.CONTRADICTED
    )


def test_gru_ode_against_csdi_and_esn_both_decide():
    gru = _each(ALL, 1.0)
    claim = _judge(
        "gru-ode-stronger-than-csdi-and-esn",
        _frame({"gru-ode": gru, "csdi": _scaled(gru, 2.0), "esn": _scaled(gru, 2.0)}),
    )
    assert claim.verdict == g.HOLDS and "of 20" in claim.effect
    claim = _judge(
        "gru-ode-stronger-than-csdi-and-esn",
        _frame({"gru-ode": gru, "csdi": _scaled(gru, 2.0), "esn": _scaled(gru, 0.5)}),
    )
    assert claim.verdict == g.CONTRADICTED and "vs esn" in claim.reason


def _guided(skips: dict[str, float]) -> pd.DataFrame:
    conditions = [(s, "id") for s in SYSTEM_NAMES]
    counts = {(s, "id"): np.full(30, skips.get(s, 0.0)) for s in SYSTEM_NAMES}
    return _frame(
        {"pidm-dp": _each(conditions, 1.0)},
        **{"d.guidance_skipped_nonfinite": {"pidm-dp": counts}, "d.guidance_phy_cutoff": {"pidm-dp": counts}},
    )


def test_gradient_explosions_under_the_schedule_are_read_from_the_records():
    claim = _judge("linear-schedule-prevents-gradient-explosions", _guided({}))
    assert claim.verdict == g.HOLDS
    claim = _judge("linear-schedule-prevents-gradient-explosions", _guided({"rabinovich_fabrikant": 32.0}))
    assert claim.verdict == g.CONTRADICTED and claim.reason.endswith("Rabinovich-Fabrikant (3D)")


def test_the_integrator_agreement_is_measured_on_the_code(monkeypatch):
    claim = _judge("dp-rk45-error-below-1e-14")
    assert claim.verdict == g.HOLDS and "relative" in claim.effect
    from pidm_bench.science import integrators

    real = integrators.dp5_step
    monkeypatch.setattr(integrators, "dp5_step", lambda f, x, p, h: real(f, x, p, h) * (1 + 1e-12))
    assert _judge("dp-rk45-error-below-1e-14").verdict == g.CONTRADICTED


def test_the_ablation_is_robust_between_half_and_twice_the_weight_or_not():
    flat = _ablation({0.5: 1.0, 1.0: 1.0, 2.0: 1.0, 5.0: 1.5})
    assert _judge("ablation-robust-in-0-5-to-2-degrades-at-5", ablation=flat).verdict == g.HOLDS
    steep = _ablation({0.5: 2.0, 1.0: 1.0, 2.0: 1.0, 5.0: 1.5})
    assert _judge("ablation-robust-in-0-5-to-2-degrades-at-5", ablation=steep).verdict == g.CONTRADICTED
    no_worse = _ablation({0.5: 1.0, 1.0: 1.0, 2.0: 1.0, 5.0: 1.0})
    assert _judge("ablation-robust-in-0-5-to-2-degrades-at-5", ablation=no_worse).verdict == g.NO_EFFECT


def _mapes(
    values: dict[tuple[str, str], float], floor: float = 50.0, rival: float | None = None
) -> pd.DataFrame:
    """pidm-dp's per-trial MAPE of (system, parameter), and the midpoint floor's."""
    columns: dict = {}
    for (system, name), value in values.items():
        c = (system, "id")
        columns.setdefault(f"m.mape.{name}", {}).setdefault("pidm-dp", {})[c] = value * (
            1 + 0.05 * (_jitter(seed=3) - 1)
        )
        columns.setdefault(f"m.mape_midpoint.{name}", {}).setdefault("pidm-dp", {})[c] = np.full(30, floor)
        if rival is not None:
            columns[f"m.mape.{name}"].setdefault("enkf-aug", {})[c] = np.full(30, rival)
    conditions = {(s, "id") for s, _ in values}
    scores = {"pidm-dp": _each(conditions, 1.0)} | ({"enkf-aug": _each(conditions, 1.0)} if rival else {})
    return _frame(scores, **columns)


HIERARCHY = {
    ("lorenz63", "rho"): 5.0,
    ("hyper5d", "p2"): 2.0,
    ("lorenz96", "F"): 8.0,
    ("lorenz63", "beta"): 22.0,
    ("rabinovich_fabrikant", "gamma"): 24.0,
}


def test_the_identification_hierarchy_needs_each_parameter_in_its_range():
    assert _judge("identification-hierarchy-global-local", _mapes(HIERARCHY)).verdict == g.HOLDS
    off = {**HIERARCHY, ("lorenz96", "F"): 14.0}
    claim = _judge("identification-hierarchy-global-local", _mapes(off))
    assert claim.verdict == g.CONTRADICTED and "Lorenz-96 (20D) F (global 1-9%)" in claim.reason


def test_identification_is_judged_on_every_parameter_against_the_floor():
    claim = _judge("implicit-system-identification", _mapes(HIERARCHY, floor=50.0, rival=1.0))
    assert claim.verdict == g.UNTESTABLE or "below the floor on 5" in claim.effect
    assert "against enkf-aug: better on 0, worse on 5" in claim.effect
    claim = _judge("implicit-system-identification", _mapes(HIERARCHY, floor=10.0))
    assert claim.verdict == g.CONTRADICTED and "Lorenz (3D) ID beta" in claim.reason


def test_the_cost_multiple_is_a_size_beside_the_papers():
    claim = _judge("pidm-dp-cost-120x-enkf", _timed(1.11, 0.039))
    assert claim.verdict == g.SMALLER and claim.effect.endswith("28x")
    assert _judge("pidm-dp-cost-120x-enkf", _timed(120.0, 1.0)).verdict == g.HOLDS
    assert (
        _judge("pidm-dp-cost-120x-enkf", _timed(0.01, 0.1)).verdict == g.CONTRADICTED
    )  # faster than the EnKF


def test_the_five_chaotic_benchmarks_and_the_lorenz96_count_are_read_from_the_cards():
    chaotic = {s: _card(1, {"chaotic": 30}) for s in SYSTEM_NAMES}
    assert _judge("five-chaotic-benchmarks", cards=chaotic).verdict == g.HOLDS
    two_periodic = {**chaotic, "hyper5d": _card(0, {"periodic": 30}), "rabinovich_fabrikant": _card(0, {})}
    claim = _judge("five-chaotic-benchmarks", cards=two_periodic)
    assert claim.verdict == g.PREMISE_FALSE and claim.effect.startswith("chaotic: 3 of 5")
    claim = _judge("lorenz96-13-positive-exponents", cards={"lorenz96": _card(6, {"hyperchaotic": 30})})
    assert claim.verdict == g.SMALLER
    assert (
        _judge("lorenz96-13-positive-exponents", cards={"lorenz96": _card(13, {"hyperchaotic": 30})}).verdict
        == g.HOLDS
    )


def test_the_estimator_error_is_against_the_spectrum_of_the_same_trials():
    cards = _chaotic_cards()
    for card in cards.values():
        for t in card.splits["id"].trials:
            object.__setattr__(t, "exponents", [0.9])
    conditions = [("lorenz63", "id"), ("rossler", "id")]
    near = _frame(
        {"linear-interp": _each(conditions, 1.0)},
        **{"m.mle_truth": {"linear-interp": {c: 0.9 * (1 + 0.001 * _jitter(seed=4)) for c in conditions}}},
    )
    assert _judge("rosenstein-estimator-error", near, cards=cards).verdict == g.HOLDS
    low = _frame(
        {"linear-interp": _each(conditions, 1.0)},
        **{"m.mle_truth": {"linear-interp": {c: 0.6 * _jitter(seed=4) for c in conditions}}},
    )
    claim = _judge("rosenstein-estimator-error", low, cards=cards)
    assert claim.verdict == g.CONTRADICTED and "Rosenstein / QR 0.6" in claim.effect


def test_the_budget_check_puts_the_papers_pidm_dp_numbers_in_place_of_ours():
    rf = ("rabinovich_fabrikant", "ood")
    # our pidm-dp 3x worse than our EnKF; the paper's PIDM-DP (0.1097) 3.2x better than an EnKF at 0.35
    enkf = {rf: 0.35 * _jitter()}
    claim = _judge("rf-ood-factor-over-enkf", _frame({"pidm-dp": {rf: 1.05 * _jitter(seed=8)}, "enkf": enkf}))
    assert claim.verdict == g.CONTRADICTED and claim.budget.startswith(f"{g.HOLDS} (changes")
    same = _judge("rf-ood-factor-over-enkf", _frame({"pidm-dp": {rf: 0.11 * _jitter(seed=8)}, "enkf": enkf}))
    assert same.verdict == g.HOLDS and same.budget.startswith(f"{g.HOLDS} (same")
    assert _judge("hyper5d-is-hyperchaotic").budget == v.NOT_ACCURACY


def test_a_claim_on_a_false_premise_says_so():
    enkf = _each(STIFF_HYPER, 1.0)
    frame = _frame({"pidm-dp": _scaled(enkf, 0.5), "enkf": enkf, "enkf-aug": enkf})
    cards = {"hyper5d": _card(0, {"periodic": 30}), "rabinovich_fabrikant": _card(0, {}, radius=12.0)}
    judged = {c.id: c for c in v.evaluate(frame, EMPTY, cards)}
    assert judged["hyper5d-is-hyperchaotic"].verdict == g.PREMISE_FALSE
    claim = judged["outperforms-enkf-stiff-hyperchaotic"]
    assert (claim.verdict, claim.rule) == (
        g.PREMISE_FALSE,
        "R5",
    ) and "hyper5d-is-hyperchaotic" in claim.reason


def test_what_the_learned_prior_adds_over_4dvar():
    var = _each(ALL, 1.0)
    helps = _judge("learned-prior-adds-over-4dvar", _frame({"pidm-dp": _scaled(var, 0.5), "4dvar": var}))
    assert helps.verdict == g.HOLDS and helps.effect.endswith(
        "pidm-dp better on 10, worse on 0, tied on 0 of 10"
    )
    hurts = _judge("learned-prior-adds-without-physics", _frame({"pure-ai": _scaled(var, 2.0), "4dvar": var}))
    assert hurts.verdict == g.CONTRADICTED


def test_what_the_physics_adds_over_score_based_assimilation():
    sda = _each(ALL, 1.0)
    claim = _judge(
        "physics-adds-over-score-based-assimilation", _frame({"pidm-dp": _scaled(sda, 0.5), "sda": sda})
    )
    assert claim.verdict == g.HOLDS and "pidm-dp better on 10" in claim.effect
    reversed_ = _judge(
        "physics-adds-over-score-based-assimilation", _frame({"pidm-dp": _scaled(sda, 2.0), "sda": sda})
    )
    assert reversed_.verdict == g.CONTRADICTED


def _coverage_frame(centre: float, spread: float = 0.03, n: int = 10) -> pd.DataFrame:
    """The probabilistic sweep's records: pidm-dp's 50% coverage per trial around ``centre``."""
    rng = np.random.default_rng(0)
    rows = [
        {"method": "pidm-dp", "system": s, "split": split, "trial": t, "m.coverage_50": centre + spread * z}
        for s, split in ALL
        for t, z in enumerate(rng.standard_normal(n))
    ]
    return pd.DataFrame(rows)


def _crps_frame(scores: dict[str, float], n: int = 10, failed: tuple[str, ...] = ()) -> pd.DataFrame:
    """Records with a CRPS per trial around each method's level (``failed``: methods whose
    every trial failed); enkf is an oracle."""
    rng = np.random.default_rng(1)
    rows = [
        {
            "method": m,
            "system": s,
            "split": split,
            "trial": t,
            "status": "failed" if m in failed else "ok",
            "oracle": m == "enkf",
            "m.crps_kind": None if m in failed else "ensemble",
            "m.crps": float("nan") if m in failed else level * float(np.exp(0.1 * rng.standard_normal())),
        }
        for m, level in scores.items()
        for s, split in ALL
        for t in range(n)
    ]
    return pd.DataFrame(rows)


def test_best_crps_pits_pidm_dps_samples_against_the_best_method_not_handed_the_truth():
    """pidm-dp's sweep CRPS against the lowest other non-oracle method on the same trials:
    the oracle never counts, a failing method scores 999, the leader is named."""
    spec = next(c for c in load_claims().claims if c.id == "pidm-dp-best-crps")

    def judged(main: dict[str, float], pidm_dp: float, failed: tuple[str, ...] = ()) -> v.Claim:
        frame = _crps_frame(main, failed=failed)
        return v.judge(spec, v.Inputs(frame, EMPTY, {}, samples=_crps_frame({"pidm-dp": pidm_dp})))

    # the EnKF (oracle) is better still, yet pidm-dp is below every method without the truth
    best = judged({"enkf": 0.1, "ienks-aug": 2.0, "linear-interp": 3.0}, 1.0)
    assert best.verdict == g.HOLDS and "vs ienks-aug" in best.effect and "10 pidm-dp" in best.effect
    beaten = judged({"enkf": 0.1, "ienks-aug": 0.5, "linear-interp": 3.0}, 1.0)
    assert beaten.verdict == g.CONTRADICTED and "best on 10 ienks-aug" in beaten.effect
    # a method whose trials all failed is scored 999, not dropped: it cannot lead
    failing = judged({"ienks-aug": 2.0, "sda": 0.2}, 1.0, failed=("sda",))
    assert failing.verdict == g.HOLDS and "sda" not in failing.effect.split("Lowest")[1]
    assert v.judge(spec, v.Inputs(_crps_frame({"ienks-aug": 2.0}), EMPTY, {})).verdict == g.UNTESTABLE


def test_pidm_dp_coverage_is_judged_against_the_nominal_level_on_the_sweep():
    """Coverage near 0.5 on every condition holds; well below it (over-confident samples)
    contradicts, and the effect says so; no sweep leaves the claim untestable."""
    spec = next(c for c in load_claims().claims if c.id == "pidm-dp-uncertainty-calibrated")

    def judged(samples):
        return v.judge(spec, v.Inputs(EMPTY, EMPTY, {}, samples=samples))

    calibrated = judged(_coverage_frame(0.5))
    assert calibrated.verdict == g.HOLDS and "within the margin on 10 of 10" in calibrated.effect
    narrow = judged(_coverage_frame(0.3))
    assert narrow.verdict == g.CONTRADICTED and "over-confident on 10" in narrow.effect
    assert "Lorenz" in narrow.effect and "0.30 [" in narrow.effect
    wide = judged(_coverage_frame(0.75))
    assert wide.verdict == g.CONTRADICTED and "under-confident on 10" in wide.effect
    assert judged(None).verdict == g.UNTESTABLE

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
    assert len(claims) == 14 and len({c.id for c in claims}) == 14
    # every kind of test a claim can name has its evidence function, and each is used
    kinds = {
        get_args(model)[0]
        for model in (a.model_fields["kind"].annotation for a in get_args(get_args(TestSpec)[0]))
    }
    assert kinds == set(v.KINDS) == {c.test.kind for c in claims}
    judged = v.evaluate(EMPTY, EMPTY, {})
    assert [c.id for c in judged] == [c.id for c in claims]
    assert [c.claim for c in judged] == [c.text for c in claims]
    # no records: every claim cannot be told, with the reason in place of the effect
    assert {c.verdict for c in judged} == {v.UNKNOWN}
    assert all(c.effect.startswith(v.MISSING_EFFECT) and c.reason for c in judged)
    rows = v.verdict_rows(EMPTY, EMPTY, {})
    assert len(rows) == len(claims) and all(len(r) == len(v.HEADERS) for r in rows)


def test_the_claims_name_built_in_methods_and_shipped_systems():
    names = set(method_names())
    for claim in load_claims().claims:
        t = claim.test.model_dump()
        named = [t.get(k) for k in ("a", "b", "method", "compare", "also_against")]
        named += list(t.get("candidates") or []) + (
            t["against"] if isinstance(t.get("against"), list) else []
        )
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


def _better(label="c", p=0.001) -> v.Contrast:
    return v.Contrast(label, 0.5, 0.4, 0.6, p, "lower")


def test_a_difference_supports_only_when_significant_in_the_claimed_direction():
    assert v.outcome(_better()) == v.SUPPORTS
    assert v.outcome(v.Contrast("c", 2.0, 1.5, 2.5, 0.001, "higher")) == v.SUPPORTS
    assert v.outcome(v.Contrast("c", 2.0, 1.5, 2.5, 0.001, "lower")) == v.CONTRADICTS  # the other way
    assert v.outcome(v.Contrast("c", 1.0, 0.9, 1.1, 0.5, "lower")) == v.CONTRADICTS  # a tie: not shown
    assert v.outcome(_better(p=ALPHA)) == v.CONTRADICTS  # the CI alone is not enough
    assert v.outcome(_better(p=ALPHA * 0.99)) == v.SUPPORTS
    assert v.outcome(_better(p=None)) == v.SUPPORTS  # judged by the CI alone where the claim says so
    assert v.outcome(v.Contrast("c", np.nan, np.nan, np.nan, np.nan, "lower")) == v.CONTRADICTS


def test_a_match_and_a_bound_have_three_outcomes():
    assert v.outcome(v.Band("m", 1.0, 0.9, 1.1, 0.25)) == v.SUPPORTS
    assert v.outcome(v.Band("m", 0.6, 0.5, 0.7, 0.25)) == v.CONTRADICTS  # below the truth
    assert v.outcome(v.Band("m", 1.6, 1.5, 1.7, 0.25)) == v.CONTRADICTS  # above it
    assert v.outcome(v.Band("m", 1.2, 0.9, 1.6, 0.25)) == v.UNDECIDED
    assert v.outcome(v.Bound("b", 3.0, 2.0, 4.0, 5.0, "below")) == v.SUPPORTS
    assert v.outcome(v.Bound("b", 6.0, 5.0, 7.0, 5.0, "below")) == v.CONTRADICTS
    assert v.outcome(v.Bound("b", 5.0, 4.0, 6.0, 5.0, "below")) == v.UNDECIDED
    assert v.outcome(v.Bound.point("b", 5.0, 5.0, "at_most")) == v.SUPPORTS
    assert v.outcome(v.Bound.point("b", 5.0, 5.0, "at_least")) == v.SUPPORTS
    assert v.outcome(v.Bound.point("b", 4.0, 5.0, "at_least")) == v.CONTRADICTS
    assert v.outcome(v.Bound.point("b", 6.0, 5.0, "at_most", refutes=False)) == v.UNDECIDED


def test_the_ladder_takes_the_first_rung_that_applies():
    ok, tie = _better("RF id"), v.Band("H5D id", 1.2, 0.9, 1.6, 0.25)
    worse = v.Contrast("L63 id", 2.0, 1.5, 2.5, 0.001, "lower")
    inside, outside = v.Contains(0.5, 0.4, 0.6, "RF id"), v.Contains(3.2, 0.4, 0.6, "RF id")
    # 1. missing: none, or fewer than the claim needs
    assert v.decide(v.Evidence(2)).label == v.UNKNOWN
    d = v.decide(v.Evidence(2, (ok,), missing="no paired records"))
    assert d.label == v.UNKNOWN and d.reason == "no paired records: 1 of 2 conditions to decide on"
    # 2. a contradiction, whatever else
    d = v.decide(v.Evidence(3, (ok, tie, worse), outside))
    assert d.label == v.FAILS and d.reason == "contradicted on 1 of 3 conditions: L63 id"
    # 3. a published number outside the CI, before an undecided unit
    d = v.decide(v.Evidence(2, (ok, tie), outside))
    assert d.label == v.FAILS and "published 3.2 lies outside RF id [0.40, 0.60]" in d.reason
    # 4. undecided
    d = v.decide(v.Evidence(2, (ok, tie), inside))
    assert d.label == v.UNKNOWN and d.reason == "undecided on 1 of 2 conditions: H5D id"
    # 5. holds
    assert v.decide(v.Evidence(1, (ok,), inside)) == v.Decision(
        v.HOLDS, "shown on all 1 conditions, its CI containing the published 0.5"
    )
    assert v.decide(v.Evidence(2, (ok, ok))).label == v.HOLDS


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
    assert claim.verdict == v.HOLDS and "against enkf-aug (the code's EnKF): better on 4" in claim.test
    worse = dict(better)
    worse[STIFF_HYPER[0]] = 2.0 * enkf[STIFF_HYPER[0]]
    claim = _judge(
        "outperforms-enkf-stiff-hyperchaotic", _frame({"pidm-dp": worse, "enkf": enkf, "enkf-aug": enkf})
    )
    assert claim.verdict == v.FAILS and "worse on 1" in claim.effect
    missing = {c: x for c, x in better.items() if c != STIFF_HYPER[0]}
    claim = _judge("outperforms-enkf-stiff-hyperchaotic", _frame({"pidm-dp": missing, "enkf": enkf}))
    assert claim.verdict == v.UNKNOWN and "3 of 4" in claim.reason


def test_the_enkf_leads_on_the_smooth_systems_or_not():
    pidm = _each(SMOOTH, 1.0)
    assert (
        _judge("enkf-ahead-on-smooth-systems", _frame({"enkf": _scaled(pidm, 0.5), "pidm-dp": pidm})).verdict
        == v.HOLDS
    )
    claim = _judge("enkf-ahead-on-smooth-systems", _frame({"enkf": _scaled(pidm, 2.0), "pidm-dp": pidm}))
    assert claim.verdict == v.FAILS and claim.effect.endswith("enkf better on 0, worse on 6, tied on 0 of 6")


def test_the_physics_constraint_is_necessary_where_it_helps_on_rf_and_hyper5d():
    pure = _each(ALL, 1.0)
    helps = {c: x * (0.5 if c in STIFF_HYPER else 1.0) for c, x in pure.items()}
    claim = _judge("physics-constraint-necessary", _frame({"pidm-dp": helps, "pure-ai": pure}))
    assert claim.verdict == v.HOLDS
    # the 10 conditions are only counted: better on the 4, tied (identical) on the other 6
    assert "on all 10 conditions pidm-dp is better on 4, worse on 0, tied on 6 of 10" in claim.test
    tie = {c: x * _jitter(seed=i) for i, (c, x) in enumerate(pure.items())}
    assert (
        _judge("physics-constraint-necessary", _frame({"pidm-dp": tie, "pure-ai": pure})).verdict == v.FAILS
    )


def test_a_published_factor_must_lie_in_the_ratio_ci():
    rf = ("rabinovich_fabrikant", "ood")
    pidm = _noise(0.1)
    frame = _frame({"enkf": {rf: 3.2 * pidm * _jitter()}, "pidm-dp": {rf: pidm}})
    claim = _judge("rf-ood-factor-over-enkf", frame)
    assert claim.verdict == v.HOLDS and "contains 3.2" in claim.test and "Wilcoxon p = " in claim.effect
    frame = _frame({"enkf": {rf: 1.5 * pidm * _jitter()}, "pidm-dp": {rf: pidm}})
    claim = _judge("rf-ood-factor-over-enkf", frame)
    assert claim.verdict == v.FAILS and "published 3.2 lies outside" in claim.reason
    frame = _frame({"enkf": {rf: 0.5 * pidm}, "pidm-dp": {rf: pidm}})  # the EnKF better
    assert _judge("rf-ood-factor-over-enkf", frame).verdict == v.FAILS
    assert _judge("rf-ood-factor-over-enkf", _frame({"pidm-dp": {rf: pidm}})).verdict == v.UNKNOWN


def test_up_to_15x_needs_every_condition_and_the_largest_ratio_at_the_published_factor():
    pidm = _each(ALL, 1.0)
    prior = {c: x * (15.4 * _jitter(seed=5) if c == ("hyper5d", "id") else 2.0) for c, x in pidm.items()}
    claim = _judge("up-to-15x-over-unconstrained-diffusion", _frame({"ddpm-prior": prior, "pidm-dp": pidm}))
    assert claim.verdict == v.HOLDS and claim.effect.startswith("largest H5D id ")
    assert claim.effect.endswith("pidm-dp better on 10 of 10 conditions")
    small = {c: 2.0 * x for c, x in pidm.items()}  # better everywhere, but only 2x
    claim = _judge("up-to-15x-over-unconstrained-diffusion", _frame({"ddpm-prior": small, "pidm-dp": pidm}))
    assert claim.verdict == v.FAILS and "published 15.4" in claim.reason
    worse = dict(prior)
    worse[("lorenz63", "id")] = 0.5 * pidm[("lorenz63", "id")]
    claim = _judge("up-to-15x-over-unconstrained-diffusion", _frame({"ddpm-prior": worse, "pidm-dp": pidm}))
    assert claim.verdict == v.FAILS and "contradicted on 1 of 10" in claim.reason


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
    assert claim.verdict == v.HOLDS and claim.effect.startswith(
        "lower at 20 of 20 (system, lambda) points, CI below 1 at 20"
    )
    claim = _judge(
        "any-positive-physics-weight-helps", ablation=_ablation({0.5: 0.3, 1.0: 0.3, 2.0: 3.0, 5.0: 0.3})
    )
    assert claim.verdict == v.FAILS and "lambda = 2: 3." in claim.effect
    # a partial sweep cannot decide the claim about every weight
    partial = _judge("any-positive-physics-weight-helps", ablation=_ablation({0.5: 0.3}))
    assert partial.verdict == v.UNKNOWN and "5 of 20" in partial.reason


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
    assert claim.verdict == v.HOLDS and "midpoint floor (14.0%) and enkf-aug (1.2%)" in claim.test
    assert _judge("rayleigh-number-identified", _sysid(2.0)).verdict == v.FAILS  # better than the paper's
    claim = _judge("rayleigh-number-identified", _sysid(20.0))  # above the floor: uninformative
    assert claim.verdict == v.FAILS and "contradicted" in claim.reason


def _mle(method: str, factor: float, truth: float = 0.5, conditions=ALL) -> pd.DataFrame:
    rec = {c: truth * factor * _jitter(seed=i) for i, c in enumerate(conditions)}
    exact = {c: np.full(30, truth) for c in conditions}
    other = {c: np.full(30, truth) for c in conditions}
    return _frame(
        {method: _each(conditions, 1.0), "enkf": _each(conditions, 1.0)},
        **{
            "m.mle_reconstruction": {method: rec, "enkf": other},
            "m.mle_truth": {method: exact, "enkf": exact},
        },
    )


def test_the_lyapunov_exponent_is_preserved_or_not():
    claim = _judge("lyapunov-exponent-preserved", _mle("pidm-dp", 1.0))
    assert (
        claim.verdict == v.HOLDS and "on the 10 conditions whose truth is chaotic (MLE > 0.05)" in claim.test
    )
    claim = _judge("lyapunov-exponent-preserved", _mle("pidm-dp", 0.5))
    assert claim.verdict == v.FAILS and claim.effect.endswith("within the margin on 0, below the truth on 10")
    claim = _judge("lyapunov-exponent-preserved", _mle("pidm-dp", 2.0))
    assert claim.verdict == v.FAILS and claim.effect.endswith("below the truth on 0, above it on 10")
    # a truth that is not chaotic is not a condition of the claim
    quiet = _mle("pidm-dp", 0.5, truth=0.01)
    assert _judge("lyapunov-exponent-preserved", quiet).verdict == v.UNKNOWN


def test_the_unconstrained_model_collapses_or_not():
    claim = _judge("unconstrained-lyapunov-collapse", _mle("ddpm-prior", 0.1))
    assert claim.verdict == v.HOLDS and claim.effect.endswith("collapsed on 10 of 10")
    claim = _judge("unconstrained-lyapunov-collapse", _mle("ddpm-prior", 1.0))
    assert claim.verdict == v.FAILS and claim.effect.endswith("collapsed on 0 of 10")
    # the method missing where the truth is chaotic: cannot tell
    frame = _mle("ddpm-prior", 0.1)
    frame = frame[~((frame.method == "ddpm-prior") & (frame.system == "lorenz63"))]
    assert _judge("unconstrained-lyapunov-collapse", frame).verdict == v.UNKNOWN


def test_pidm_dp_against_the_strongest_learned_baseline_on_each_condition():
    gru = _each(ALL, 1.0)
    learned = {"gru-ode": gru, "csdi": _scaled(gru, 50.0), "esn": _scaled(gru, 30.0)}
    claim = _judge("lowest-rmse-against-learned-baselines", _frame({"pidm-dp": _scaled(gru, 0.5), **learned}))
    assert claim.verdict == v.HOLDS and claim.effect.startswith(
        "significantly lower on 10 of 10: L63 id vs gru-ode 0.50"
    )
    claim = _judge("lowest-rmse-against-learned-baselines", _frame({"pidm-dp": _scaled(gru, 2.0), **learned}))
    assert claim.verdict == v.FAILS and claim.effect.startswith("significantly lower on 0 of 10")


def test_pidm_dp_against_the_strongest_baseline_without_the_parameters():
    enks = _each(ALL, 1.0)
    others = {"enks-aug": enks, "enkf-aug": _scaled(enks, 3.0)}
    claim = _judge("alternative-to-ensemble-assimilation", _frame({"pidm-dp": _scaled(enks, 0.5), **others}))
    assert claim.verdict == v.HOLDS and "pidm-dp / enks-aug (the strongest" in claim.test
    # better than the augmented filter, worse than the stronger smoother: does not hold
    claim = _judge("alternative-to-ensemble-assimilation", _frame({"pidm-dp": _scaled(enks, 2.0), **others}))
    assert claim.verdict == v.FAILS and claim.effect.endswith(
        "pidm-dp better on 0, worse on 10, tied on 0 of 10"
    )


def _card(n_positive: int | None, labels: dict[str, int], radius: float = 12.0) -> DynamicsCard:
    stiff = StiffnessEntry.model_construct(
        radius_max=radius, ratio_median=3.7, radius_median=1.0, ratio_max=9.0
    )
    split = SplitEntry.model_construct(
        label_counts={"hyperchaotic": 0, "chaotic": 0, "periodic": 0, **labels},
        trials=[TrialEntry.model_construct(stiffness=stiff)],
    )
    canonical = CanonicalEntry.model_construct(n_positive=n_positive, exponents=[0.3, 0.1, -0.001, None])
    return DynamicsCard.model_construct(canonical=canonical, splits={"id": split, "ood": split})


def test_the_hyperchaotic_premise_is_read_from_the_spectrum():
    periodic = {"hyper5d": _card(0, {"periodic": 30})}
    claim = _judge("hyper5d-is-hyperchaotic", cards=periodic)
    assert claim.verdict == v.FAILS and claim.effect.startswith("canonical: 0 positive exponents")
    hyper = {"hyper5d": _card(2, {"hyperchaotic": 30})}
    claim = _judge("hyper5d-is-hyperchaotic", cards=hyper)
    assert claim.verdict == v.HOLDS and claim.effect.endswith("id: hyperchaotic 30; ood: hyperchaotic 30")
    assert _judge("hyper5d-is-hyperchaotic").verdict == v.UNKNOWN
    assert (
        _judge("hyper5d-is-hyperchaotic", cards={"hyper5d": _card(None, {"periodic": 30})}).verdict
        == v.UNKNOWN
    )


def test_the_stiffness_premise_is_read_from_the_jacobian():
    claim = _judge(
        "rabinovich-fabrikant-is-stiff", cards={"rabinovich_fabrikant": _card(1, {}, radius=1500.0)}
    )
    assert claim.verdict == v.HOLDS and claim.effect.startswith("largest eigenvalue modulus 1500.0")
    claim = _judge("rabinovich-fabrikant-is-stiff", cards={"rabinovich_fabrikant": _card(1, {}, radius=12.0)})
    assert claim.verdict == v.FAILS and "median stiffness ratio 3.7" in claim.effect
    no_card = _judge("rabinovich-fabrikant-is-stiff")
    assert no_card.verdict == v.UNKNOWN and "has not been rendered" in no_card.effect


def _timed(pidm: float, enkf: float) -> pd.DataFrame:
    c = ("lorenz63", "id")
    return _frame(
        {"pidm-dp": {c: _noise(1.0)}, "enkf": {c: _noise(1.0)}},
        **{"t.reconstruct_seconds": {"pidm-dp": {c: np.full(30, pidm)}, "enkf": {c: np.full(30, enkf)}}},
    )


def test_the_speed_estimate_is_confirmed_refuted_or_left_open():
    assert _judge("strided-sampler-speed", _timed(2.0, 0.5)).verdict == v.HOLDS
    claim = _judge("strided-sampler-speed", _timed(1.11, 0.039))
    assert (
        claim.verdict == v.FAILS
        and claim.effect == "pidm-dp 1.11 s, enkf 0.039 s per trajectory: 28x the EnKF's time"
    )
    # slower than 3 s on our CPU but within 10x of the EnKF: the GPU estimate is not refuted
    assert _judge("strided-sampler-speed", _timed(5.0, 1.0)).verdict == v.UNKNOWN


def test_agreement_with_a_published_number_needs_equivalence_not_a_large_p():
    ours = pd.Series({"rmse_mean": 4.3, "rmse_std": 0.3, "n": 30})
    assert agreement(ours, 4.28, 0.2, 30)[2] == "agrees"
    wide = pd.Series({"rmse_mean": 4.3, "rmse_std": 3.0, "n": 30})
    assert agreement(wide, 4.28, 3.0, 10)[2] == "cannot tell"  # the Welch p is large, yet no agreement
    far = pd.Series({"rmse_mean": 8.0, "rmse_std": 0.3, "n": 30})
    assert agreement(far, 4.28, 0.2, 30)[2] == "differs"
    assert agreement(None, 4.28, 0.2, 30)[2] == "cannot tell"

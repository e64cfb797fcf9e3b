"""The verdict and the reproduction report's agreement: each claim is judged by a paired
effect size with its CI, agreement with a published number only by an equivalence test."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pidm_bench.render import verdict as v
from pidm_bench.render.reproduction import agreement


def _frame(scores: dict[str, dict[tuple[str, str], np.ndarray]]) -> pd.DataFrame:
    rows = []
    for method, by_condition in scores.items():
        for (system, split), values in by_condition.items():
            for trial, value in enumerate(values):
                rows.append(
                    {
                        "method": method,
                        "system": system,
                        "split": split,
                        "trial": trial,
                        v.SCORE: float(value),
                    }
                )
    return pd.DataFrame(rows)


def _noise(scale: float, n: int = 30, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).lognormal(0.0, 0.3, n) * scale


def test_a_clearly_better_method_is_better_and_a_tie_is_a_tie():
    base = _noise(1.0)
    frame = _frame({"a": {("lorenz63", "id"): 0.5 * base}, "b": {("lorenz63", "id"): base}})
    p = v.paired(frame, "a", "b", "lorenz63", "id")
    assert p.ratio == pytest.approx(0.5) and p.high < 1 and v._better(p)
    tie = _frame(
        {
            "a": {("lorenz63", "id"): base * _noise(1.0, seed=1) / np.mean(_noise(1.0, seed=1))},
            "b": {("lorenz63", "id"): base},
        }
    )
    q = v.paired(tie, "a", "b", "lorenz63", "id")
    assert q.low < 1 < q.high and not v._better(q) and not v._worse(q)


def test_the_stiff_and_hyperchaotic_claim_needs_every_condition():
    better = {c: 0.5 * _noise(1.0, seed=i) for i, c in enumerate(v.STIFF_HYPER)}
    enkf = {c: _noise(1.0, seed=i) for i, c in enumerate(v.STIFF_HYPER)}
    assert (
        v.claim_beats_enkf_on_stiff_and_hyperchaotic(
            _frame({"pidm-dp": better, "enkf": enkf, "enkf-aug": enkf})
        ).verdict
        == v.HOLDS
    )
    worse = dict(better)
    worse[v.STIFF_HYPER[0]] = 2.0 * enkf[v.STIFF_HYPER[0]]
    claim = v.claim_beats_enkf_on_stiff_and_hyperchaotic(
        _frame({"pidm-dp": worse, "enkf": enkf, "enkf-aug": enkf})
    )
    assert claim.verdict == v.FAILS and "worse on 1" in claim.effect
    missing = {c: x for c, x in better.items() if c != v.STIFF_HYPER[0]}
    assert (
        v.claim_beats_enkf_on_stiff_and_hyperchaotic(
            _frame({"pidm-dp": missing, "enkf": enkf, "enkf-aug": enkf})
        ).verdict
        == v.UNKNOWN
    )


def test_a_published_factor_must_lie_in_the_ratio_ci():
    pidm = _noise(0.1)
    jitter = _noise(1.0, seed=3) / np.mean(_noise(1.0, seed=3))
    frame = _frame(
        {
            "enkf": {("rabinovich_fabrikant", "ood"): 3.2 * pidm * jitter},
            "pidm-dp": {("rabinovich_fabrikant", "ood"): pidm},
        }
    )
    assert v.claim_rf_ood_factor(frame).verdict == v.HOLDS
    frame = _frame(
        {
            "enkf": {("rabinovich_fabrikant", "ood"): 1.5 * pidm},
            "pidm-dp": {("rabinovich_fabrikant", "ood"): pidm},
        }
    )
    assert v.claim_rf_ood_factor(frame).verdict == v.FAILS


def test_the_hyperchaotic_premise_is_read_from_the_spectrum():
    periodic = {
        "hyper5d": {
            "canonical": {"n_positive": 0, "exponents": [-0.0005, -0.2, -0.2]},
            "splits": {"id": {"label_counts": {"periodic": 30}}, "ood": {"label_counts": {"periodic": 30}}},
        }
    }
    assert v.claim_hyperchaotic(periodic).verdict == v.FAILS
    hyper = {
        "hyper5d": {
            "canonical": {"n_positive": 2, "exponents": [0.3, 0.1, 0.0]},
            "splits": {"id": {"label_counts": {"hyperchaotic": 30}}, "ood": {"label_counts": {}}},
        }
    }
    assert v.claim_hyperchaotic(hyper).verdict == v.HOLDS
    assert v.claim_hyperchaotic({}).verdict == v.UNKNOWN


def test_agreement_with_a_published_number_needs_equivalence_not_a_large_p():
    ours = pd.Series({"rmse_mean": 4.3, "rmse_std": 0.3, "n": 30})
    assert agreement(ours, 4.28, 0.2, 30)[2] == "agrees"
    wide = pd.Series({"rmse_mean": 4.3, "rmse_std": 3.0, "n": 30})
    assert agreement(wide, 4.28, 3.0, 10)[2] == "cannot tell"  # the Welch p is large, yet no agreement
    far = pd.Series({"rmse_mean": 8.0, "rmse_std": 0.3, "n": 30})
    assert agreement(far, 4.28, 0.2, 30)[2] == "differs"
    assert agreement(None, 4.28, 0.2, 30)[2] == "cannot tell"

"""The three systems where the paper's premises hold (issue 31): their vector fields and
Jacobians, the science their dynamics certify (chaos, two positive exponents, stiffness) and
their frozen test files, kept apart from the paper's five."""

import numpy as np
import pandas as pd
import pytest
import torch

from pidm_bench.cli.arguments import systems as parse_systems
from pidm_bench.core.errors import BenchError
from pidm_bench.core.registry import get_method
from pidm_bench.data import build as build_mod
from pidm_bench.data.api import load_test_set
from pidm_bench.data.manifest import load_manifest
from pidm_bench.data.regimes import load_regimes, trial_spectra
from pidm_bench.data.store import sha256_file
from pidm_bench.execution.api import run_spec
from pidm_bench.render.formats import MISSING
from pidm_bench.render.leaderboard import OVERALL_RANK, premise_summary_rows, summary_rows
from pidm_bench.science.dynamics import SETTINGS, SpectrumSettings, jacobian, stiffness
from pidm_bench.science.integrators import dp5_step
from pidm_bench.systems import (
    ALL_SYSTEM_NAMES,
    PREMISE_SYSTEM_NAMES,
    PREMISE_SYSTEMS,
    SYSTEM_NAMES,
    get_system,
)
from pidm_bench.systems.hindmarsh_rose import TIME_UNIT

PREMISE = ("rabinovich_fabrikant_chaotic", "hyper_rossler", "hindmarsh_rose")


def _by_hand(name: str, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The published equations, written out independently of the suite's modules."""
    if name == "rabinovich_fabrikant_chaotic":
        (u, v, w), (alpha, gamma) = x, p
        return np.array(
            [v * (w - 1 + u**2) + gamma * u, u * (3 * w + 1 - u**2) + gamma * v, -2 * w * (alpha + u * v)]
        )
    if name == "hyper_rossler":
        (u, v, w, q), (a, b, c, d) = x, p
        return np.array([-v - w, u + a * v + q, b + u * w, -c * w + d * q])
    (u, v, w), (r, current) = x, p
    hr = [v - u**3 + 3 * u**2 - w + current, 1 - 5 * u**2 - v, r * (4 * (u + 1.6) - w)]
    return TIME_UNIT * np.array(hr)


def test_the_papers_five_stay_the_default_suite_and_lookup_finds_all_eight():
    assert SYSTEM_NAMES == ("lorenz63", "rossler", "hyper5d", "lorenz96", "rabinovich_fabrikant")
    assert PREMISE_SYSTEM_NAMES == PREMISE and ALL_SYSTEM_NAMES == SYSTEM_NAMES + PREMISE
    assert [get_system(n).name for n in ALL_SYSTEM_NAMES] == list(ALL_SYSTEM_NAMES)
    assert parse_systems("all") == list(SYSTEM_NAMES) and parse_systems("premise") == list(PREMISE)
    # a premise system certifies a regime; none of the paper's five claims one
    assert all(PREMISE_SYSTEMS[n].premise_regimes for n in PREMISE)
    assert not any(get_system(n).premise_regimes for n in SYSTEM_NAMES)


@pytest.mark.parametrize("name", PREMISE)
def test_vector_field_is_the_published_one_in_numpy_and_torch(name):
    system = get_system(name)
    rng = np.random.default_rng(1)
    lo, hi = system.ranges("id").T
    x = rng.normal(size=(5, system.state_dim)) * 2
    p = rng.uniform(lo, hi, size=(5, system.param_dim))
    f_np = system.vector_field(x, p)
    np.testing.assert_allclose(
        f_np, [_by_hand(name, xi, pi) for xi, pi in zip(x, p, strict=True)], rtol=1e-13
    )
    f_t = system.vector_field(torch.tensor(x), torch.tensor(p)).numpy()
    np.testing.assert_allclose(f_t, f_np, rtol=1e-14, atol=1e-12)


def _on_attractor(name: str, n: int = 8, span: float = 30.0) -> np.ndarray:
    """``n`` states 50 steps apart along one orbit at the canonical parameters, after
    ``span`` time units of DP5 (the spectrum's step) from a start that stays bounded."""
    system = get_system(name)
    h = SETTINGS[name].h
    x = np.array(START[name], dtype=float)
    p = np.asarray(system.canonical_params)
    states = []
    for k in range(round(span / h) + n * 50):
        x = dp5_step(system.vector_field, x, p, h)
        if k >= round(span / h) and k % 50 == 0:
            states.append(x)
    assert np.all(np.abs(states) < system.amplitude_bound)
    return np.array(states)


# starts inside each initial box from which the canonical orbit stays bounded
START = {
    "rabinovich_fabrikant_chaotic": (-1.0, 0.0, 0.5),
    "hyper_rossler": (-10.0, -6.0, 0.0, 10.0),
    "hindmarsh_rose": (-1.0, -5.0, 3.1),
}
# the premise systems whose frozen files are built (the data-dependent tests run on these)
BUILT = tuple(n for n in PREMISE if n in load_manifest()["systems"])


@pytest.mark.parametrize("name", PREMISE)
def test_jacobian_matches_central_finite_differences(name):
    system = get_system(name)
    states = _on_attractor(name)
    p = np.asarray(system.canonical_params)
    jac = jacobian(system.vector_field, torch.tensor(states), torch.tensor(np.tile(p, (len(states), 1))))
    eps = 1e-6
    for k, x in enumerate(states):
        fd = np.stack(
            [
                (system.vector_field(x + eps * e, p) - system.vector_field(x - eps * e, p)) / (2 * eps)
                for e in np.eye(system.state_dim)
            ],
            axis=1,
        )
        scale = max(1.0, float(np.abs(fd).max()))
        np.testing.assert_allclose(jac[k].numpy(), fd, rtol=0, atol=1e-8 * scale)


def test_rabinovich_fabrikant_exponents_sum_to_its_constant_divergence():
    """The divergence is 2 (gamma - alpha) everywhere, so the spectrum of any bounded orbit
    sums to it; on the QR method's numerical flow to the DP5 step's accuracy (1e-6 here)."""
    system = get_system("rabinovich_fabrikant_chaotic")
    x0 = _on_attractor(system.name, n=2)
    p = np.array([system.canonical_params, (1.11, 0.86)])
    spectrum = trial_spectra(
        system.name, x0, p, SpectrumSettings(h=0.02, transient=1.0, duration=10.0, qr_every=5)
    )
    np.testing.assert_allclose(spectrum.exponents.sum(axis=1), 2 * (p[:, 1] - p[:, 0]), atol=1e-6)
    # and on the frozen table, from 1000 time units of every test trajectory
    if system.name not in BUILT:
        return
    rows = [r for k, r in load_regimes().items() if k[0] == system.name]
    params = {split: load_test_set(system.name, split).params for split in ("id", "ood")}
    for r in rows:
        alpha, gamma = params[r.split][r.trial]
        if r.label != "unbounded":
            assert abs(r.exponent_sum - 2 * (gamma - alpha)) < 1e-5


@pytest.mark.slow
def test_hyper_rossler_has_two_positive_exponents_at_canonical_parameters():
    """A short run (100 time units after 10 of transient, one start on the attractor; about
    10^4 DP5 steps of the tangent dynamics): lambda_1 in [0.09, 0.2], lambda_2 in [0.004,
    0.04] and lambda_4 in [-30, -18] (Wolf et al. 1985: 0.11, 0.02, 0, -25; four starts gave
    lambda_2 0.009-0.015 and lambda_3 -0.008 to 0.003 at this length). At 100 time units the
    zero tolerance 5 / T is 0.05, so the regime itself is the card's (1000 time units)."""
    system = get_system("hyper_rossler")
    x0 = _on_attractor(system.name, n=1)
    p = np.asarray(system.canonical_params)[None]
    short = SpectrumSettings(h=0.01, transient=10.0, duration=100.0, qr_every=5)
    lam = trial_spectra(system.name, x0, p, short).exponents[0]
    assert 0.09 < lam[0] < 0.2 and 0.004 < lam[1] < 0.04 and -30 < lam[3] < -18


def test_hindmarsh_rose_is_stiff_on_the_attractor():
    """The stiffness ratio max |Re mu| / min |Re mu| of the Jacobian along the canonical
    orbit, and along every test window where the files are built, is at least 1e2 in median
    (the slow variable's rate r against the fast spikes')."""
    system = get_system("hindmarsh_rose")
    orbit = _on_attractor(system.name, n=200, span=60.0)
    assert stiffness(system.vector_field, orbit, np.asarray(system.canonical_params)).ratio_median >= 1e2
    for split in ("id", "ood") if system.name in BUILT else ():
        ts = load_test_set(system.name, split)
        ratios = [
            stiffness(system.vector_field, s[::5], p).ratio_median
            for s, p in zip(ts.states, ts.params, strict=True)
        ]
        assert min(ratios) >= 1e2


def test_frozen_files_match_the_manifest_and_the_papers_ten_are_untouched():
    manifest = load_manifest()
    assert build_mod.verify() == []
    for name in BUILT:
        entry = manifest["systems"][name]
        for split in ("id", "ood"):
            ts = load_test_set(name, split)
            assert ts.states.shape == (30, 1000, get_system(name).state_dim)
            lo, hi = get_system(name).ranges(split).T
            assert np.all((ts.params >= lo) & (ts.params <= hi))
            assert entry["splits"][split]["split_redraws"] >= 0
    paper = {
        n: {s: manifest["systems"][n]["files"][s]["sha256"] for s in ("id", "ood")} for n in SYSTEM_NAMES
    }
    assert {
        n: {
            s: sha256_file(build_mod.datasets_dir() / f"{n}-{s}-obs10-noise05.parquet") for s in ("id", "ood")
        }
        for n in SYSTEM_NAMES
    } == FROZEN_PAPER_FILES
    assert paper == FROZEN_PAPER_FILES


# the sha256 of the paper's ten frozen files before the premise systems were added
FROZEN_PAPER_FILES = {
    "lorenz63": {
        "id": "923fdbe29b1b9f5181212db647b0b6d1906d08eec8ba8f6efa0cdd18a7e20feb",
        "ood": "aeea1e311da1f54a8fae0da8f2d113773f213e9c79a673c283f4cc62cb22422d",
    },
    "rossler": {
        "id": "4ece76c4ea793f44b168ddf8c7a2757dfdcb133cdf8d517811367492a3b212a5",
        "ood": "0b12b368076b85c5890705d850df87afb62e75962a2c05db11c8456ae0c4da85",
    },
    "hyper5d": {
        "id": "70f7fb06a55647ad5608ce7f484b3e09b011afec4462601f6d5dd02323b730a4",
        "ood": "248bc9c6e2ffb87dc4b8d51cf29ab5da89dd5d737460d7d4f5db2271f3014517",
    },
    "lorenz96": {
        "id": "c671578ef228742a6c23c3b9e705dcd7bf42c15df0b891f5f14fc08ac52b21c0",
        "ood": "7349e0c783998aed38be1b9c478c5d7424b4fbbe2e512fbbe608baef7dd71c0d",
    },
    "rabinovich_fabrikant": {
        "id": "d2dd7e483be2455fcb4d540321ae950d945641b51b5d00d5619741459533fac2",
        "ood": "0bb3a45a95094e6251ca143a091c1b81be8b8f8ca2d14290c44d8b1f2ef315f8",
    },
}


def test_run_takes_the_premise_suite_by_name_and_beside_the_papers(tmp_path):
    # a folder of this test's own: a fixed /tmp path may belong to another user
    spec = run_spec("linear-interp", "premise", "id", trials=1, profile="smoke", results_dir=tmp_path)
    assert spec.systems == list(PREMISE)
    both = run_spec(
        "linear-interp",
        ["all", "premise"],
        "id",
        trials=1,
        profile="smoke",
        results_dir=tmp_path,
    )
    assert both.systems == list(ALL_SYSTEM_NAMES)
    assert parse_systems("all,premise") == list(ALL_SYSTEM_NAMES)
    with pytest.raises(BenchError, match="premise"):  # the error names the suites it takes
        run_spec("linear-interp", "nosuch", "id", profile="smoke", results_dir=tmp_path)


@pytest.mark.parametrize("name", PREMISE)
def test_ensemble_sub_steps_keep_rk4_stable_on_the_attractor(name):
    """Every ensemble method's profiles state sub-steps for the premise systems, few enough
    that RK4's stability bound (h |lambda| < 2.8) holds on the canonical orbit with the
    margin the validation sweep found (docs: methods/enkf.py)."""
    system = get_system(name)
    states = _on_attractor(name, n=200, span=60.0)
    p = np.tile(np.asarray(system.canonical_params), (len(states), 1))
    radius = np.abs(
        np.linalg.eigvals(jacobian(system.vector_field, torch.tensor(states), torch.tensor(p)).numpy())
    )
    for method in ("enkf", "enks", "enkf-aug", "enks-aug", "ienks", "ienks-aug"):
        cls = get_method(method)
        for profile in ("smoke", "cpu", "paper"):
            k = cls.default_config(profile, system)["substeps"]
            assert 0.05 / k * radius.max() < 2.8, (method, profile, k)


def _stats(ranks: dict[tuple[str, str, str], float]) -> pd.DataFrame:
    """Per-condition statistics as the leaderboard reads them, from (method, system, split)
    -> rank."""
    rows = [
        {
            "method": m,
            "system": s,
            "split": sp,
            "rank": r,
            "rmse_mean": r,
            "rmse_std": 0.1,
            "n": 30,
            "diverged": 0,
            "failed": 0,
            "oracle": False,
            "dirty": 0,
            "floor_state": None,
            "isolation": "sandbox",
        }
        for (m, s, sp), r in ranks.items()
    ]
    return pd.DataFrame(rows)


def test_each_suite_ranks_on_its_own_conditions_and_the_overall_rank_on_all():
    ranks = {("a", "lorenz63", "id"): 1, ("b", "lorenz63", "id"): 2}
    ranks |= {("a", "hindmarsh_rose", "id"): 2, ("b", "hindmarsh_rose", "id"): 1}
    ranks |= {("a", "hyper_rossler", "id"): 2, ("b", "hyper_rossler", "id"): 1}
    stats = _stats(ranks)
    headers, rows = summary_rows(stats)
    paper = {r[0]: r[headers.index("mean rank")] for r in rows}
    assert paper == {"a": "1.00", "b": "2.00"} and "hindmarsh_rose id" not in headers
    headers, rows = premise_summary_rows(stats)
    premise = {r[0]: (r[headers.index("mean rank")], r[headers.index(OVERALL_RANK)]) for r in rows}
    assert premise == {"b": ("1.00", "1.33"), "a": ("2.00", "1.67")}
    assert [r[0] for r in rows] == ["b", "a"] and "lorenz63 id" not in headers
    # a method missing a condition of either suite has no overall rank
    headers, rows = premise_summary_rows(stats[~((stats.method == "a") & (stats.system == "lorenz63"))])
    assert {r[0]: r[headers.index(OVERALL_RANK)] for r in rows}["a"] == MISSING

"""Beyond the paper's one point: named protocols (observed fraction x noise, partial
observation, irregular times) drawn deterministically from the frozen truth, capability
checks, the sweep, and the grid's rendering."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pidm_bench.data.api import load_test_set
from pidm_bench.data.paths import datasets_dir
from pidm_bench.data.protocols import GRIDS, get_protocol
from pidm_bench.render.grid import _significance
from pidm_bench.store.results import load_records
from pidm_bench.systems import get_system


def test_the_grids_name_the_issues_protocols_and_partial_channels():
    assert len(GRIDS["sparsity-noise"]) == 16 and "obs2-noise20" in GRIDS["sparsity-noise"]
    assert get_protocol("obs2-noise01").density == 0.02 and get_protocol("obs2-noise01").noise_std == 0.01
    assert get_protocol("obs10-noise05-partial").kind == "partial"
    assert get_protocol("obs10-noise05-irregular").kind == "irregular"
    observed = {
        name: [get_system(name).state_names[c] for c in get_system(name).partial_channels]
        for name in ("lorenz63", "rabinovich_fabrikant", "rossler", "hyper5d", "lorenz96")
    }
    assert observed["lorenz63"] == ["x"] and observed["rabinovich_fabrikant"] == ["x"]
    assert observed["rossler"] == ["x", "y"] and observed["hyper5d"] == ["x1", "x2"]
    assert observed["lorenz96"] == [f"x{i:02d}" for i in range(1, 21, 2)]


def test_partial_observation_hides_the_other_channels_and_keeps_the_frozen_truth():
    partial = load_test_set("rossler", "id", "obs10-noise05-partial")
    frozen = load_test_set("rossler", "id")
    np.testing.assert_array_equal(partial.states, frozen.states)
    assert partial.channels.tolist() == [True, True, False]
    observed = partial.y[partial.mask]
    assert np.isfinite(observed[:, :2]).all() and np.isnan(observed[:, 2]).all()


def test_irregular_times_are_a_poisson_process_off_the_grid_with_exact_values():
    ts = load_test_set("lorenz63", "id", "obs10-noise05-irregular")
    assert not ts.mask.any()
    counts = np.isfinite(ts.obs_times).sum(axis=1)
    assert 80 < counts.mean() < 120 and counts.std() > 3  # Poisson(~100): its count varies
    t = ts.obs_times[0][np.isfinite(ts.obs_times[0])]
    dt = ts.times[1] - ts.times[0]
    assert np.mean(np.abs((t - ts.times[0]) / dt - np.round((t - ts.times[0]) / dt)) > 1e-6) > 0.99
    system, params = get_system("lorenz63"), ts.params[0]
    k = int((t[5] - ts.times[0]) // dt)
    exact = solve_ivp(
        lambda _, x: system.vector_field(x, params),
        (ts.times[k], t[5]),
        ts.states[0, k],
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
    ).y[:, -1]
    noise = ts.obs_y_norm[0, 5] - ts.normalisation.normalise_states(exact)
    assert np.all(np.abs(noise) < 5 * 0.05) and np.abs(noise).max() > 1e-4  # the noise, nothing else


def test_derived_observations_are_frozen_by_their_committed_hash(tmp_path, monkeypatch):
    committed = json.loads((datasets_dir() / "protocols.json").read_text())
    assert len(committed) == 5 * 2 * (len(GRIDS["all"]) - 1)
    monkeypatch.setenv("PIDM_BENCH_CACHE", str(tmp_path))  # derived anew, not read from a cache
    for protocol in ("obs2-noise20", "obs10-noise05-partial", "obs10-noise05-irregular"):
        assert load_test_set("rossler", "ood", protocol).sha256 == committed[f"rossler/ood/{protocol}"]


def _sweep(results_dir, method, grid, **kw):
    from pidm_bench.execution.sweep import sweep

    return sweep(
        method,
        grid,
        trials=2,
        systems=["lorenz63"],
        profile="smoke",
        results_dir=results_dir,
        progress=False,
        **kw,
    )


def test_an_unsupported_protocol_is_skipped_with_one_line_and_no_record(results_dir, capsys):
    counts = _sweep(results_dir, "linear-interp", "partial")
    assert counts == {"obs10-noise05-partial": {"lorenz63": {"unsupported": 2}}}
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "does not declare partial_observation" in err
    assert not load_records(results_dir, protocol=None)


def test_the_ensemble_filter_runs_on_partial_and_irregular_observations(results_dir):
    counts = _sweep(results_dir, "enkf", "partial")
    assert counts["obs10-noise05-partial"]["lorenz63"]["ok"] == 2
    partial = load_records(results_dir, protocol="obs10-noise05-partial")
    assert all(r["metrics"]["rmse_unobserved_channels"] > 0 for r in partial)
    assert _sweep(results_dir, "enkf", "irregular")["obs10-noise05-irregular"]["lorenz63"]["ok"] == 2
    _sweep(results_dir, "linear-interp", "irregular")
    irregular = {
        (r["method"], r["trial"]): r["metrics"]["rmse"]
        for r in load_records(results_dir, protocol="obs10-noise05-irregular")
    }
    assert all(irregular[("enkf", i)] < irregular[("linear-interp", i)] for i in range(2))


def test_a_sweep_resumes_keeps_protocols_apart_and_stays_out_of_the_leaderboard(results_dir, tmp_path):
    from pidm_bench.render.grid import write_grid

    _sweep(results_dir, "linear-interp", "sparsity-noise")
    again = _sweep(results_dir, "linear-interp", "sparsity-noise")
    assert all(c["lorenz63"] == {"skipped": 2} for c in again.values())
    records = load_records(results_dir, protocol=None)
    assert {r["protocol"] for r in records} == set(GRIDS["sparsity-noise"]) and len(records) == 32
    files = sorted(p.name for p in Path(results_dir).rglob("*.jsonl"))
    assert "lorenz63-id.jsonl" in files and "lorenz63-id@obs2-noise01.jsonl" in files
    assert {r["protocol"] for r in load_records(results_dir)} == {"obs10-noise05"}  # the leaderboard's view
    paths = write_grid(results_dir, "smoke", tmp_path / "out")
    text = (tmp_path / "out" / "grid.md").read_text()
    assert "Which method wins where" in text and "obs2-noise20" in text
    assert any(p.suffix == ".svg" for p in paths)


@pytest.mark.parametrize("name", ["obs10", "obs0-noise05", "obs10-noise05-sideways"])
def test_a_malformed_protocol_is_one_line_naming_the_form(name):
    from pidm_bench.core.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match=r"obs\{1..100\}-noise\{NN\}\[-partial\|-irregular\]"):
        get_protocol(name)


def test_the_wins_table_counts_only_methods_not_handed_the_truth():
    import pandas as pd

    from pidm_bench.render.grid import winners, wins_section
    from pidm_bench.store.results import SCORE

    rows = []
    for protocol, order in (
        ("obs2-noise01", "abc"),
        ("obs2-noise20", "acb"),
        ("obs10-noise05-partial", "abc"),
    ):
        for rank, method in enumerate(order):
            for trial in range(6):
                rows.append(
                    {
                        "system": "lorenz63",
                        "protocol": protocol,
                        "method": method,
                        "trial": trial,
                        SCORE: 1.0 + rank + 0.01 * trial,
                        "oracle": method == "a",
                        "t.parameters": 1000 if method == "c" else None,
                    }
                )
    table = winners(pd.DataFrame(rows)).set_index("protocol")
    assert set(table.best) == {"a"} and table.p.lt(0.05).all()  # a beats its runner-up on every trial
    assert table.best_without_truth.to_dict() == {
        "obs2-noise01": "b",
        "obs2-noise20": "c",
        "obs10-noise05-partial": "b",
    }
    section = wins_section(table.reset_index())
    by_method = {row[0]: row[1:] for row in section.rows}
    assert section.headers[1] == "2% observed" and "partial" in section.headers
    assert by_method["b"][0] == "1 / 2" and by_method["c"][0] == "1 / 2"
    assert by_method["b"][section.headers.index("partial") - 1] == "1 / 1"
    assert "a" not in by_method
    learned = wins_section(table.reset_index(), "best_learned").rows
    assert [row[0] for row in learned] == ["c"] and learned[0][1] == "2 / 2"  # c is the only learned one


def test_the_best_against_second_p_value_never_prints_a_bare_0_or_1():
    assert _significance(1.0) == "not significant (p > 0.999)"
    assert _significance(1e-6) == "p < 0.001"
    assert _significance(0.0123) == "p = 0.012"
    assert _significance(0.4) == "not significant (p = 0.400)"

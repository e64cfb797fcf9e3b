"""The probabilistic scores end to end: the ensemble methods return their members (the
filter's means and the smoother's mean unchanged by carrying them), PIDM-DP draws K
samples without moving its point estimate, the runner records CRPS, coverage, spread-skill
and rank histograms (CRPS = MAE for a point estimate) through the worker's wire, the record
schema checks them, and the CRPS pages render, saying so where records predate them."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from pidm_bench.data.api import load_test_set
from pidm_bench.data.batching import make_batch
from pidm_bench.execution.runner import run
from pidm_bench.execution.spec import RunSpec
from pidm_bench.methods.ensemble import (
    Climatology,
    FilterSettings,
    rts_smooth,
    rts_smooth_members,
    run_filter,
)
from pidm_bench.render.probabilistic import NO_SCORES, POINT_LABEL, write_probabilistic_tables
from pidm_bench.science.integrators import rk4_integrate
from pidm_bench.store.record_schema import record_problem
from pidm_bench.store.results import load_records
from pidm_bench.systems import get_system

pytestmark = pytest.mark.xdist_group("probabilistic_records")

LORENZ = get_system("lorenz63")


def _lorenz_run(n_trials: int, n_steps: int, rng: np.random.Generator) -> np.ndarray:
    params = np.tile([10.0, 28.0, 8.0 / 3.0], (n_trials, 1))
    x = rng.normal([0.0, 0.0, 25.0], 5.0, size=(n_trials, 3))
    out = np.empty((n_trials, n_steps, 3))
    for k in range(n_steps + 100):
        if k >= 100:
            out[:, k - 100] = x
        x = rk4_integrate(LORENZ.vector_field, x, params, 0.05, 5)
    return out


def _filter_inputs():
    rng = np.random.default_rng(0)
    truth = _lorenz_run(2, 200, rng)
    mask = rng.random((2, 200)) < 0.2
    y = np.where(mask[..., None], truth + rng.normal(size=truth.shape), np.nan)
    climatology = Climatology.from_trajectories(_lorenz_run(3, 200, rng), 5)
    params = np.tile([10.0, 28.0, 8.0 / 3.0], (2, 1))[:, None]
    initial = np.stack([climatology.draw(np.random.default_rng(s), 20) for s in (1, 2)])
    return truth, mask, y, initial, lambda e: rk4_integrate(LORENZ.vector_field, e, params, 0.05, 1)


def _filter(keep_members: bool):
    truth, mask, y, initial, forecast = _filter_inputs()
    settings = FilterSettings(inflation=1.02, keep_gains=True, keep_members=keep_members)
    rngs = [np.random.default_rng(s) for s in (1, 2)]
    return truth, run_filter(initial, forecast, y, mask, np.ones(3), rngs, settings)


def test_carrying_members_leaves_the_filter_and_smoother_means_bit_for_bit():
    """The path without members is the code before samples existed: the means, gains and
    smoothed means with members kept are identical to it, and the smoothed members average
    to the smoothed mean (to float32 rounding)."""
    _, without = _filter(keep_members=False)
    truth, with_members = _filter(keep_members=True)
    assert without.members_a is None and without.members_f is None
    for field in ("mean_a", "mean_f", "gains", "final"):
        np.testing.assert_array_equal(getattr(with_members, field), getattr(without, field))
    smoothed = rts_smooth(with_members.mean_a, with_members.mean_f, with_members.gains, 0.99)
    np.testing.assert_array_equal(smoothed, rts_smooth(without.mean_a, without.mean_f, without.gains, 0.99))
    assert with_members.members_a.shape == (2, 20, 200, 3) and with_members.members_a.dtype == np.float32
    np.testing.assert_allclose(with_members.members_a.mean(axis=1), with_members.mean_a, atol=1e-4)
    members = rts_smooth_members(with_members.members_a, with_members.members_f, with_members.gains, 0.99)
    np.testing.assert_allclose(members.mean(axis=1), smoothed, atol=1e-3)
    # the smoothed members are tighter around the truth than the analysis members
    spread_a = with_members.members_a[:, :, :150].std(axis=1).mean()
    assert members[:, :, :150].std(axis=1).mean() < spread_a
    assert np.abs(smoothed - truth).mean() < np.abs(with_members.mean_a - truth).mean()


def test_pidm_dp_draws_k_samples_and_keeps_its_point_estimate():
    from pidm_bench.methods.pidm_dp.method import PIDMDP, extra_seeds

    ts = load_test_set("lorenz63", "id")
    batch = make_batch(ts, [0, 1])
    config = PIDMDP.default_config("smoke", LORENZ)
    one = PIDMDP(LORENZ, config)
    one.progress = False
    three = PIDMDP(LORENZ, {**config, "posterior_samples": 3})
    three.model = one.model  # the same (untrained) network
    single = one.reconstruct(batch)
    many = three.reconstruct(batch)
    assert single.samples is None
    np.testing.assert_array_equal(many.states, single.states)
    np.testing.assert_array_equal(many.params, single.params)
    assert many.samples.shape == (2, 3, 1000, 3) and many.samples.dtype == np.float32
    np.testing.assert_array_equal(many.samples[:, 0], single.states.astype(np.float32))
    assert not np.allclose(many.samples[:, 1], many.samples[:, 0])
    assert not np.allclose(many.samples[:, 1], many.samples[:, 2])
    seeds = extra_seeds(batch.seeds, 2)
    assert seeds.shape == (2, 2) and len({int(s) for s in seeds.ravel()} | set(batch.seeds.tolist())) == 6


@pytest.fixture(scope="module")
def smoke_records(tmp_path_factory):
    """enkf, csdi and linear-interp on 3 Lorenz-63 test trials at the smoke profile, each
    in its worker process (the samples cross the wire); csdi trained one epoch on a few
    trajectories, since only its records are under test."""
    results = tmp_path_factory.mktemp("probabilistic") / "results"
    quick = {"csdi": {"epochs": 1, "n_train": 4, "n_val": 2}}
    for method in ("enkf", "csdi", "linear-interp"):
        spec = RunSpec(
            method=method,
            overrides=quick.get(method, {}),
            systems=["lorenz63"],
            splits=["id"],
            trials=3,
            profile="smoke",
            results_dir=results,
            progress=False,
        )
        assert run(spec)["lorenz63"].get("ok") == 3
    return results, load_records(results)


def test_runner_records_ensemble_scores_and_point_scores(smoke_records):
    _, records = smoke_records
    by = {m: [r for r in records if r["method"] == m] for m in ("enkf", "csdi", "linear-interp")}
    for method, members in (("enkf", 16), ("csdi", 3)):
        for r in by[method]:
            m = r["metrics"]
            assert m["crps_kind"] == "ensemble" and m["crps_members"] == members
            assert len(m["rank_histogram"]) == members + 1 and sum(m["rank_histogram"]) == 1000 * 3
            assert 0 <= m["coverage_50"] <= m["coverage_90"] <= 1
            assert m["spread_skill"] > 0 and 0 < m["crps"] < m["rmse"]
    for r in by["linear-interp"]:
        m = r["metrics"]
        assert m["crps_kind"] == "point" and m["coverage_90"] is None and m["rank_histogram"] is None
        # a point estimate's CRPS is its MAE: between RMSE / sqrt(L D) and RMSE
        assert m["rmse"] / np.sqrt(3000) < m["crps"] <= m["rmse"]


def test_records_schema_checks_the_probabilistic_fields(smoke_records):
    _, records = smoke_records
    ensemble = next(r for r in records if r["method"] == "enkf")
    point = next(r for r in records if r["method"] == "linear-interp")
    assert record_problem(ensemble) is None and record_problem(point) is None
    old = copy.deepcopy(point)
    for key in [k for k in old["metrics"] if k.startswith(("crps", "coverage", "spread"))]:
        del old["metrics"][key]
    assert record_problem(old) is None  # records from before these scores still load
    bad = copy.deepcopy(point)
    bad["metrics"]["coverage_90"] = 0.9
    assert "coverage_90" in record_problem(bad)
    short = copy.deepcopy(ensemble)
    short["metrics"]["rank_histogram"] = short["metrics"]["rank_histogram"][:-1]
    assert "rank_histogram" in record_problem(short)
    lost = copy.deepcopy(ensemble)  # a diverged trial's NaN scores carry no ranks
    lost.update(status="diverged")
    lost["metrics"].update(crps=float("nan"), rank_histogram=None)
    assert record_problem(lost) is None
    kind = copy.deepcopy(ensemble)
    kind["metrics"]["crps_kind"] = "sampled"
    assert "crps_kind" in record_problem(kind)


def test_crps_pages_rank_by_crps_and_mark_point_estimates(smoke_records, tmp_path):
    _, records = smoke_records
    write_probabilistic_tables(records, tmp_path)
    summary = (tmp_path / "leaderboard_crps.md").read_text()
    assert "enkf" in summary and "csdi" in summary
    assert f"linear-interp ({POINT_LABEL})" not in summary  # the summary says it in its own column
    assert POINT_LABEL in summary and "ensemble, S = 16" in summary
    conditions = (tmp_path / "leaderboard_crps_conditions.md").read_text()
    assert f"linear-interp ({POINT_LABEL})" in conditions
    assert "leaderboard_rank_histograms.md" in {p.name for p in tmp_path.iterdir()}
    ranks = (tmp_path / "leaderboard_rank_histograms.md").read_text()
    assert "| enkf " in ranks and "linear-interp" not in ranks


def test_crps_pages_say_when_records_have_no_probabilistic_scores(smoke_records, tmp_path):
    _, records = smoke_records
    old = copy.deepcopy(records)
    for r in old:
        r["metrics"] = {k: v for k, v in r["metrics"].items() if not k.startswith(("crps", "coverage"))}
    write_probabilistic_tables(old, tmp_path)
    for stem in ("leaderboard_crps", "leaderboard_crps_conditions"):
        assert NO_SCORES in (tmp_path / f"{stem}.md").read_text()
        assert (tmp_path / f"{stem}.html").exists()


def test_every_official_method_is_scored_and_records_without_the_scores_are_named(tmp_path):
    from pathlib import Path

    from pidm_bench.systems import SYSTEM_NAMES

    official = Path(__file__).resolve().parents[1] / "leaderboard" / "results"
    records = load_records(official, "cpu").of_systems(SYSTEM_NAMES)  # the paper's suite, as published
    methods = sorted({r["method"] for r in records})
    # the official rerun scored every trial of every method
    assert records and all(
        "crps_kind" in (r.get("metrics") or {}) for r in records if r["status"] != "failed"
    )
    write_probabilistic_tables(records, tmp_path)
    page = (tmp_path / "leaderboard_crps.md").read_text()
    assert all(f"| {m}" in page for m in methods) and "Not shown" not in page
    # records made before the scores (here: two methods' scores taken away) are named as left off
    older = ("enkf", "linear-interp")
    mixed = copy.deepcopy([r for r in records if r["method"] in (*older, "ienks-aug")])
    for r in mixed:
        if r["method"] in older:
            r["metrics"] = {k: v for k, v in r["metrics"].items() if not k.startswith(("crps", "coverage"))}
    write_probabilistic_tables(mixed, tmp_path / "mixed")
    page = (tmp_path / "mixed" / "leaderboard_crps.md").read_text()
    assert "| ienks-aug" in page and ", ".join(older) in page and "| enkf " not in page
    # records without any scores: the page says so instead of failing
    old = [r for r in mixed if r["method"] in older]
    write_probabilistic_tables(old, tmp_path / "old")
    assert NO_SCORES in (tmp_path / "old" / "leaderboard_crps.md").read_text()


def test_the_publish_step_writes_the_crps_view_beside_the_rmse_one(smoke_records, tmp_path):
    from pidm_bench.render.publish import write_leaderboard

    results, _ = smoke_records
    names = {p.name for p in write_leaderboard(results, "smoke", tmp_path)}
    assert {"leaderboard.md", "leaderboard_crps.md", "leaderboard_crps_conditions.md"} <= names
    assert "enkf" in (tmp_path / "leaderboard_crps.md").read_text()


def test_coverage_page_gives_each_sampling_method_its_coverage_with_a_ci(smoke_records, tmp_path):
    """The coverage table: one row per sampling method and condition, the mean coverage of
    the central 50% interval inside its bootstrap CI, the 90% one only from 19 members (enkf
    has 16 at the smoke profile), no row for a point estimate."""
    from pidm_bench.render.probabilistic import coverage_rows

    _, records = smoke_records
    headers, rows = coverage_rows(records)
    by = {r[0].split()[0]: dict(zip(headers, r, strict=True)) for r in rows}
    assert set(by) == {"enkf", "csdi"} and any(r[0] == "enkf †" for r in rows)  # the oracle marked
    enkf = [r for r in records if r["method"] == "enkf"]
    mean = np.mean([r["metrics"]["coverage_50"] for r in enkf])
    cell = by["enkf"]["coverage 50% [95% CI]"]
    value, low, high = (float(x) for x in cell.replace("[", "").replace("]", "").replace(",", "").split())
    assert value == pytest.approx(mean, abs=5e-4) and low <= value <= high
    assert by["enkf"]["coverage 90% [95% CI]"] == "—" and by["enkf"]["trials"] == "3"
    # csdi draws 3 samples at the smoke profile, the fewest whose 50% interval can reach 0.5;
    # with 2 (csdi's cpu profile) the cell is empty, not a coverage that cannot be nominal
    assert by["csdi"]["coverage 50% [95% CI]"] != "—"
    two = copy.deepcopy([r for r in records if r["method"] == "csdi"])
    for r in two:
        r["metrics"]["crps_members"] = 2
    _, (row,) = coverage_rows(two)
    assert row[4] == "—" and row[2] == "2"
    write_probabilistic_tables(records, tmp_path)
    assert "| enkf " in (tmp_path / "leaderboard_coverage.md").read_text()


def test_the_probabilistic_sweep_gets_pages_of_its_own(smoke_records, tmp_path):
    """Records under results/probabilistic (the K-sample sweep) render as *_k8 pages beside
    the leaderboard's, which they never enter."""
    import shutil

    from pidm_bench.render.probabilistic import SWEEP_FOLDER
    from pidm_bench.render.publish import write_leaderboard

    results, _ = smoke_records
    copy_dir = tmp_path / "results"
    shutil.copytree(results, copy_dir)
    sweep = copy_dir / SWEEP_FOLDER / "smoke" / "csdi"
    sweep.parent.mkdir(parents=True)
    shutil.move(copy_dir / "smoke" / "csdi", sweep)
    names = {p.name for p in write_leaderboard(copy_dir, "smoke", tmp_path / "out")}
    assert {"leaderboard_crps_k8.md", "leaderboard_coverage_k8.md"} <= names
    assert "| csdi " in (tmp_path / "out" / "leaderboard_crps_k8.md").read_text()
    assert "| csdi " not in (tmp_path / "out" / "leaderboard_crps.md").read_text()

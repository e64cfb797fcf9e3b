"""Data generation, regimes, observation protocol, frozen files and the manifest."""

import shutil

import numpy as np
import pandas as pd
import pytest
import torch

from pidm_bench.core.errors import DatasetError, UnknownNameError
from pidm_bench.data import build as build_mod
from pidm_bench.data.api import DataHashWarning, load_test_set, load_training_set, load_validation_trials
from pidm_bench.data.cache import trajectory_hash
from pidm_bench.data.generate import GeneratorSettings, classify_regime, generate_trajectory
from pidm_bench.data.manifest import load_manifest, save_manifest
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.protocols import get_protocol
from pidm_bench.data.store import read_test_set
from pidm_bench.systems import SYSTEM_NAMES, get_system


def test_sample_times_are_exactly_dt_k():
    times = GeneratorSettings().kept_times
    assert len(times) == 1000
    np.testing.assert_array_equal(times, np.arange(700, 1700) * 0.05)
    np.testing.assert_allclose(np.diff(times), 0.05, atol=1e-12)


def test_each_trajectory_has_its_own_reproducible_stream():
    system = get_system("rossler")
    a = generate_trajectory(system, "train", 42, 7)
    b = generate_trajectory(system, "train", 42, 7)
    c = generate_trajectory(system, "train", 42, 8)
    assert trajectory_hash(a.states, a.params) == trajectory_hash(b.states, b.params)
    assert not np.allclose(a.params, c.params)
    lo, hi = system.ranges("id").T
    assert np.all((a.params >= lo) & (a.params <= hi))
    assert a.states.shape == (1000, 3) and np.max(np.abs(a.states)) < system.amplitude_bound


def test_regime_labels_from_the_data():
    t = np.arange(1000) * 0.05
    settled = np.stack([8 + 5 * np.exp(-t) * np.cos(3 * t), 8 + 0 * t, 27 + 0 * t], axis=1)
    cycle = np.stack([np.sin(2 * t), np.cos(2 * t), 0.5 * np.sin(4 * t)], axis=1)
    assert classify_regime(settled) == "fixed_point"
    assert classify_regime(cycle) == "periodic"
    lorenz = get_system("lorenz63")
    from scipy.integrate import solve_ivp

    p = np.array(lorenz.canonical_params)
    sol = solve_ivp(
        lambda _, x: lorenz.vector_field(x, p),
        (0, 85),
        [1.0, 1.0, 20.0],
        t_eval=np.arange(1700) * 0.05,
        rtol=1e-9,
        atol=1e-9,
    )
    assert classify_regime(sol.y.T[700:]) == "chaotic"


def test_protocol_names_and_noise_in_normalised_units():
    proto = get_protocol("obs10-noise05")
    assert (proto.density, proto.noise_std) == (0.10, 0.05)
    assert get_protocol("obs5-noise10").density == 0.05
    with pytest.raises(UnknownNameError, match="obs10-noise05"):
        get_protocol("dense")
    states = np.zeros((1000, 3))
    norm = Normalisation(np.full(3, -10.0), np.full(3, 10.0), np.zeros(1), np.ones(1))
    mask, y_norm, y = proto.observe(states, norm, seed=1)
    assert mask.sum() == 100 and np.isnan(y[~mask]).all()
    # zero states map to 0 in normalised units; what remains is the noise
    assert abs(np.std(y_norm[mask]) - 0.05) < 0.01
    np.testing.assert_allclose(np.std(y[mask]), 0.05 * 10, rtol=0.2)
    again = proto.observe(states, norm, seed=1)
    np.testing.assert_array_equal(again[0], mask)


def test_normalisation_round_trip_numpy_and_torch():
    rng = np.random.default_rng(0)
    states = rng.normal(size=(4, 50, 3)) * 7 + 2
    params = rng.uniform(1, 3, size=(4, 2))
    norm = Normalisation.fit(states, params)
    z = norm.normalise_states(states)
    assert z.min() == pytest.approx(-1, abs=1e-6) and z.max() == pytest.approx(1, abs=1e-6)
    np.testing.assert_allclose(norm.denormalise_states(z), states)
    zt = norm.normalise_states(torch.tensor(states))
    np.testing.assert_allclose(zt.numpy(), z)
    np.testing.assert_allclose(norm.denormalise_params(norm.normalise_params(params)), params)


@pytest.mark.parametrize("system", SYSTEM_NAMES)
def test_committed_test_sets_match_manifest_and_read_without_the_package(system):
    manifest = load_manifest()
    entry = manifest["systems"][system]
    for split in ("id", "ood"):
        ts = load_test_set(system, split)
        assert ts.states.shape == (30, 1000, get_system(system).state_dim)
        assert ts.mask.sum(axis=1).tolist() == [100] * 30
        lo, hi = get_system(system).ranges(split).T
        assert np.all((ts.params >= lo) & (ts.params <= hi))
        df = pd.read_parquet(build_mod.datasets_dir() / entry["files"][split]["path"])
        assert {"trial", "step", "t", "observed", "regime"} <= set(df.columns)
        assert df["observed"].sum() == 3000
    assert sum(entry["splits"]["train"]["regimes"].values()) == 900


def test_verify_names_a_changed_file_and_the_fix(tmp_path, monkeypatch):
    src = build_mod.datasets_dir()
    copy = tmp_path / "datasets"
    shutil.copytree(src, copy)
    assert build_mod.verify(copy) == []
    target = copy / load_manifest(copy)["systems"]["rossler"]["files"]["id"]["path"]
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0x01
    target.write_bytes(bytes(data))
    problems = build_mod.verify(copy)
    # outside a checkout the fix is a reinstall (a rebuild would freeze other trajectories)
    assert len(problems) == 1 and target.name in problems[0] and "PIDM_BENCH_DATASETS" in problems[0]
    monkeypatch.setenv("PIDM_BENCH_DATASETS", str(copy))
    with pytest.raises(DatasetError, match="sha256"):
        load_test_set("rossler", "id")
    with pytest.raises(DatasetError):
        read_test_set(copy / "nope.parquet")


def test_training_data_hash_is_recorded_and_checked_against_the_manifest(tmp_path, monkeypatch):
    """Regeneration is bit-identical on one machine (a fresh cache gives the same hash), but
    chaotic integration amplifies last-bit BLAS/libm differences between CPUs, so it need
    not match a manifest built elsewhere: then, and only then, a DataHashWarning names both
    hashes and the data's own hash is what gets recorded."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataHashWarning)
        data = load_training_set("lorenz63", "train", n=3, progress=False)
    assert data.states.shape == (3, 1000, 3)
    mismatch = data.data_hash != data.manifest_hash
    assert any(issubclass(w.category, DataHashWarning) for w in caught) == mismatch
    monkeypatch.setenv("PIDM_BENCH_CACHE", str(tmp_path / "fresh-cache"))
    again = load_training_set("lorenz63", "train", n=3, progress=False)
    assert again.data_hash == data.data_hash
    copy = tmp_path / "datasets"
    shutil.copytree(build_mod.datasets_dir(), copy)
    manifest = load_manifest(copy)
    manifest["systems"]["lorenz63"]["splits"]["train"]["trajectory_hashes"][0] = "0" * 16
    save_manifest(manifest, copy)
    with pytest.warns(DataHashWarning, match="differs from the manifest"):
        data = load_training_set("lorenz63", "train", n=3, directory=copy, progress=False)
    assert data.data_hash != data.manifest_hash


def test_build_keeps_the_frozen_files_of_a_built_system(tmp_path, monkeypatch):
    copy = tmp_path / "datasets"
    shutil.copytree(build_mod.datasets_dir(), copy)
    before = {p.name: p.read_bytes() for p in copy.iterdir()}
    import pidm_bench.data.api as api_mod

    real = api_mod.trajectories

    def first_two(name, spec, indices=None, **kw):
        return real(name, spec, range(spec.first_index, spec.first_index + 2), **kw)

    monkeypatch.setattr(api_mod, "trajectories", first_two)
    report = build_mod.build(["rossler"], workers=1, directory=copy, progress=False)
    assert len(report) == 1 and "frozen test files kept" in report[0] and "--refreeze" in report[0]
    assert {p.name: p.read_bytes() for p in copy.iterdir()} == before


def test_other_protocols_are_drawn_once_from_the_frozen_truth(tmp_path, monkeypatch):
    monkeypatch.setenv("PIDM_BENCH_CACHE", str(tmp_path))
    sparse = load_test_set("rossler", "id", protocol="obs5-noise10")
    frozen = load_test_set("rossler", "id")
    np.testing.assert_array_equal(sparse.states, frozen.states)
    assert sparse.mask.sum(axis=1).tolist() == [50] * 30
    again = load_test_set("rossler", "id", protocol="obs5-noise10")
    np.testing.assert_array_equal(again.mask, sparse.mask)


def test_validation_trials_are_observed_like_a_test_set():
    val = load_validation_trials("rossler")
    clean = load_training_set("rossler", "val", progress=False)
    np.testing.assert_array_equal(val.states, clean.states)
    assert val.mask.sum(axis=1).tolist() == [100] * len(clean)
    observed = val.mask[0]
    noise = val.y_norm[0][observed] - val.normalisation.normalise_states(val.states[0][observed])
    assert 0.03 < noise.std() < 0.07  # the protocol's 0.05 in normalised units
    np.testing.assert_array_equal(load_validation_trials("rossler").y_norm, val.y_norm)

"""The regimes table: one Lyapunov-spectrum label per frozen test trajectory, hashed beside
the test files, read by ``regime_of``, agreeing with the dynamics cards, and each row's
exponents summing to the time-averaged divergence of the vector field."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from pidm_bench.core.errors import DatasetError
from pidm_bench.data import build as build_mod
from pidm_bench.data.manifest import load_manifest
from pidm_bench.data.paths import datasets_dir
from pidm_bench.data.regimes import REGIMES_NAME, load_regimes, parse_table, regime_of, table_text
from pidm_bench.data.store import sha256_file
from pidm_bench.science.dynamics import REGIMES, SETTINGS
from pidm_bench.store import dynamics_card
from pidm_bench.store.dynamics_card import load_card
from pidm_bench.systems import ALL_SYSTEM_NAMES, SYSTEM_NAMES, get_system

CARDS = Path(__file__).resolve().parents[1] / "leaderboard" / "dynamics"
# |sum of exponents - time-averaged divergence| on a bounded row, relative to max(1, |div|).
# Where the divergence is constant (Lorenz-63, Hyper5D, Lorenz-96, both Rabinovich-Fabrikants)
# the QR method's sum is log det of the numerical flow, equal to it to the DP5 step's accuracy
# (absolute 2e-4: Lorenz-96 at h = 0.025 gives 1.1e-4, Lorenz-63 4e-5); where it varies along
# the orbit (Rossler: a + x - c; Hindmarsh-Rose, whose spikes last about two samples of the
# re-orthonormalisation grid) the average is sampled on that grid only and carries its error
# (Rossler 4e-4 of |div|, Hindmarsh-Rose 1.7e-3).
DIVERGENCE_TOLERANCE = 5e-3
CONSTANT_DIVERGENCE_TOLERANCE = 2e-4
# Hyperchaotic Rossler: one OOD orbit's (trial 20) z spikes reach rho(J) h ~ 1.3 at h = 0.01, where the
# DP5 step's determinant departs from exp(h tr J); its sum misses the divergence by 5%, the
# other 58 bounded rows by < 5e-4 (the check that flags the step as too coarse there)
STEP_LIMITED = {"hyper_rossler": 0.06}
# the systems whose frozen files are built (the paper's five and the premise systems built)
BUILT = tuple(n for n in ALL_SYSTEM_NAMES if n in load_manifest()["systems"])


def test_every_test_trajectory_of_every_system_has_one_row():
    table = load_regimes()
    assert len(table) == 60 * len(BUILT) and set(SYSTEM_NAMES) <= set(BUILT)
    for name in BUILT:
        for split in ("id", "ood"):
            labels = [regime_of(name, split, t) for t in range(30)]
            assert set(labels) <= set(REGIMES)
            assert len(table[(name, split, 0)].exponents) == get_system(name).state_dim


def test_the_table_is_hashed_in_the_manifest_and_a_changed_byte_is_named(tmp_path, monkeypatch):
    entry = load_manifest()["regimes"]
    assert entry["sha256"] == sha256_file(datasets_dir() / REGIMES_NAME)
    assert set(entry["settings"]) == set(BUILT)
    copy = tmp_path / "datasets"
    shutil.copytree(datasets_dir(), copy)
    path = copy / REGIMES_NAME
    path.write_text(path.read_text().replace("chaotic", "periodic", 1))
    problems = build_mod.verify(copy)
    assert len(problems) == 1 and REGIMES_NAME in problems[0] and "sha256" in problems[0]
    with pytest.raises(DatasetError, match="sha256"):
        regime_of("lorenz63", "id", 0, directory=copy)
    with pytest.raises(DatasetError, match="no row for lorenz63 id trial 30"):
        regime_of("lorenz63", "id", 30)


def test_the_table_text_round_trips_exactly():
    text = (datasets_dir() / REGIMES_NAME).read_text()
    assert table_text(parse_table(text)) == text


def test_exponents_sum_to_the_time_averaged_divergence():
    gaps = {}
    for (name, _, _), row in load_regimes().items():
        if row.label != "unbounded":
            gap = abs(row.exponent_sum - row.divergence) / max(1.0, abs(row.divergence))
            gaps[name] = max(gaps.get(name, 0.0), gap)
    assert set(gaps) == set(BUILT)
    for name, gap in gaps.items():
        assert gap < STEP_LIMITED.get(name, DIVERGENCE_TOLERANCE), (name, gap)
    constant = ("lorenz63", "hyper5d", "lorenz96", "rabinovich_fabrikant", "rabinovich_fabrikant_chaotic")
    for name in set(constant) & set(BUILT):
        assert gaps[name] < CONSTANT_DIVERGENCE_TOLERANCE, (name, gaps[name])


def test_an_unbounded_row_has_no_exponents_and_an_escape_time():
    rows = [r for r in load_regimes().values() if r.label == "unbounded"]
    for r in rows:
        assert np.isnan(r.exponents).all() and np.isfinite(r.escape_time) and r.n_positive is None


@pytest.mark.parametrize("path", sorted(CARDS.glob("*.json")), ids=lambda p: p.stem)
def test_the_cards_agree_with_the_table(path):
    card = load_card(path)
    for split, entry in card.splits.items():
        labels = [regime_of(card.system, split, t.trial) for t in entry.trials]
        assert labels == [t.label for t in entry.trials]


def test_a_card_reads_its_trials_from_the_table_under_the_same_settings(monkeypatch):
    from pidm_bench.data.api import load_test_set

    test_sets = {s: load_test_set("rossler", s) for s in ("id", "ood")}
    rows, sha = dynamics_card._trial_rows("rossler", test_sets, SETTINGS["rossler"])
    assert sha == load_manifest()["regimes"]["sha256"]
    assert [r.label for r in rows["ood"]] == [regime_of("rossler", "ood", t) for t in range(30)]


def test_premise_splits_are_mostly_in_their_regime_and_count_their_redraws():
    manifest = load_manifest()
    premise = [n for n in BUILT if get_system(n).premise_regimes]
    assert "rabinovich_fabrikant_chaotic" in premise
    for name in premise:
        system = get_system(name)
        for split in ("id", "ood"):
            labels = [regime_of(name, split, t) for t in range(30)]
            assert sum(label in system.premise_regimes for label in labels) > 15
            entry = manifest["systems"][name]["splits"][split]
            assert entry["spectrum_regimes"] == {r: labels.count(r) for r in set(labels)}
            assert entry["first_index"] == 30 * entry["split_redraws"]

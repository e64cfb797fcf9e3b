"""The tuner (pidm_bench/tuning): declared search spaces, a tiny study on the smoke profile
(reproducible, recorded in full, never near a test file), the CPU-time caps and pruning."""

from __future__ import annotations

import json
import time

import numpy as np
import optuna
import pytest
import torch

import pidm_bench.data.api
import pidm_bench.data.store
from pidm_bench.cli import build_parser
from pidm_bench.cli.tune import cmd_tune
from pidm_bench.core.registry import get_method
from pidm_bench.core.search_space import Choice, FloatRange, IntRange, space_for, space_problems
from pidm_bench.data.batching import make_training_data
from pidm_bench.methods.csdi.diffusion import QuadSchedule, sample
from pidm_bench.methods.csdi.model import CSDINet
from pidm_bench.systems import SYSTEM_NAMES, get_system
from pidm_bench.tuning.budget import EpochMonitor, OverCap, cpu_limit
from pidm_bench.tuning.study import run_study

TUNED = ["pidm-dp", "csdi", "gru-ode", "esn", "4dvar", "sda"]
SYSTEM = get_system("lorenz63")
# a space that trains the smoke PIDM-DP network in well under a second per trial
TINY = {"lr": FloatRange(1e-4, 1e-2, log=True), "epochs": IntRange(1, 3), "steps": Choice([4, 8])}


def _burn(seconds: float) -> None:
    """Spend ``seconds`` of CPU time in this process."""
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


@pytest.fixture
def no_test_files(monkeypatch):
    """Any attempt to read a frozen test set fails the test."""

    def refuse(*args, **kwargs):
        raise AssertionError(f"the tuner read a test file: {args}")

    monkeypatch.setattr(pidm_bench.data.api, "load_test_set", refuse)
    monkeypatch.setattr(pidm_bench.data.api, "read_test_set", refuse)
    monkeypatch.setattr(pidm_bench.data.store, "read_test_set", refuse)


@pytest.mark.parametrize("name", TUNED)
@pytest.mark.parametrize("system", SYSTEM_NAMES)
def test_every_search_space_is_a_valid_override_of_the_cpu_profile(name, system):
    cls = get_method(name)
    assert space_for(cls, get_system(system)), f"{name} declares no search space"
    assert space_problems(cls, get_system(system)) == []


def test_lorenz96_is_never_offered_a_first_width_below_its_channels():
    widths = space_for(get_method("pidm-dp"), get_system("lorenz96"))["widths"].options
    assert min(w[0] for w in widths) >= 24


def test_the_variants_of_pidm_dp_take_its_result():
    for name in ("pure-ai", "ddpm-prior"):
        assert space_for(get_method(name), SYSTEM) == {}


def test_a_space_that_is_no_override_is_named():
    cls = get_method("gru-ode")
    bad = type("Bad", (cls,), {"search_space": {"no_such_key": IntRange(1, 2), "hidden": Choice(["wide"])}})
    problems = space_problems(bad, SYSTEM)
    assert any("no_such_key" in p for p in problems)
    assert any("hidden" in p and "int" in p for p in problems)


@pytest.mark.parametrize("name", ["pidm-dp", "csdi", "gru-ode", "sda"])
def test_each_learned_method_passes_the_monitor_to_its_training_loop(name):
    cls = get_method(name)
    config = cls.configure("smoke", SYSTEM, {"epochs": 2, "patience": 2})
    data = make_training_data(SYSTEM.name, progress=False)
    seen: list[tuple[int, float]] = []
    data.monitor = lambda epoch, val_loss: seen.append((epoch, val_loss))
    cls(SYSTEM, config).fit(data)
    assert [e for e, _ in seen] == [0, 1]
    assert all(np.isfinite(v) for _, v in seen)


def test_a_tiny_study_is_reproducible_and_records_every_trial(tmp_path, no_test_files):
    results = [
        run_study("pidm-dp", "lorenz63", 3, tmp_path / str(run), profile="smoke", space=TINY, val_trials=2)
        for run in range(2)
    ]
    first, second = (
        json.loads((tmp_path / str(run) / "pidm-dp-lorenz63.json").read_text()) for run in range(2)
    )
    assert first["finished"] and first["trials"] == 3 and len(first["records"]) == 3
    assert first["sampler"]["name"] == "TPESampler" and first["sampler"]["seed"] == 0
    assert first["validation_trials"] == [8, 9]  # after the smoke profile's 8 early-stopping trajectories
    for a, b in zip(first["records"], second["records"], strict=True):
        assert a["state"] == "complete"
        assert a["overrides"] == b["overrides"] and a["score"] == b["score"]
        assert set(a["overrides"]) == set(TINY)
        assert a["fit_cpu_s"] > 0 and a["reconstruct_cpu_s_per_trajectory"] > 0 and a["n_parameters"] > 0
        assert len(a["rmse_per_trial"]) == 2 and len(a["val_loss_per_epoch"]) == a["overrides"]["epochs"]
    best = min(first["records"], key=lambda r: r["score"])
    assert first["best"] == {"number": best["number"], "overrides": best["overrides"], "score": best["score"]}
    assert results[0]["best"] == first["best"]


def test_trials_over_a_cpu_cap_are_stopped_and_never_chosen(tmp_path, no_test_files):
    over_fit = run_study(
        "pidm-dp", "lorenz63", 2, tmp_path, profile="smoke", space=TINY, val_trials=2, fit_cap=1e-3
    )
    assert [r["state"] for r in over_fit["records"]] == ["over_cap", "over_cap"]
    assert {r["over_cap"] for r in over_fit["records"]} == {"fit"}
    assert all(r["over_cap_excess"] > 0 for r in over_fit["records"])  # the sampler's constraint
    assert all(r["fit_cpu_s"] < 1.0 for r in over_fit["records"])  # stopped, not run to the end
    assert over_fit["best"] is None
    slow = run_study(
        "pidm-dp", "lorenz63", 2, tmp_path, profile="smoke", space=TINY, val_trials=2, reconstruct_cap=1e-4
    )
    assert {r["over_cap"] for r in slow["records"]} == {"reconstruct"}
    assert all(r["fit_cpu_s"] is None for r in slow["records"])  # too slow to sample: never trained
    assert slow["best"] is None


def test_the_cpu_limit_interrupts_work_in_progress():
    start = time.process_time()
    with pytest.raises(OverCap, match="fit over its cap"), cpu_limit(0.05, "fit"):
        _burn(5.0)
    assert time.process_time() - start < 1.0
    with cpu_limit(5.0, "fit"):  # within the limit: nothing happens, and the timer is disarmed after
        _burn(0.01)
    _burn(0.1)


def _trial(pruner: optuna.pruners.BasePruner) -> optuna.Trial:
    return optuna.create_study(pruner=pruner).ask()


def test_the_monitor_gives_up_on_a_training_run_projected_over_its_cap():
    monitor = EpochMonitor(_trial(optuna.pruners.NopPruner()), epochs=100, cap=1.0, start=time.process_time())
    monitor(0, 1.0)
    _burn(0.05)
    with pytest.raises(OverCap) as exc:
        monitor(1, 0.9)  # 0.05 s per epoch, 98 to go
    assert exc.value.projected > 1.0
    assert monitor.val_losses == [1.0, 0.9]


def test_the_monitor_prunes_when_the_pruner_says_so():
    monitor = EpochMonitor(_trial(optuna.pruners.ThresholdPruner(upper=0.5)), epochs=None, cap=1e9, start=0.0)
    monitor(0, 0.4)
    with pytest.raises(optuna.TrialPruned):
        monitor(1, 0.6)


def test_the_tune_command_is_registered():
    args = build_parser().parse_args(["tune", "--method", "esn", "--system", "lorenz63", "--trials", "2"])
    assert args.func is cmd_tune and args.trials == 2 and args.out == "leaderboard/tuning"
    assert args.profile == "cpu" and args.seed == 0


def test_csdi_strided_sampler_over_every_step_is_the_ancestral_one():
    """``sample_steps`` (searched by the tuner) at T visits the reference's steps exactly."""
    torch.manual_seed(0)
    net = CSDINet(3, 8, 1, 2, 16, 8, 4, dropout=0.0).eval()
    schedule = QuadSchedule(1e-4, 0.5, 10)
    values = torch.randn(2, 3, 20)
    mask = torch.rand(2, 3, 20) < 0.3

    def run(n_steps):
        g = torch.Generator().manual_seed(1)
        with torch.no_grad():
            return sample(net, schedule, values, mask, lambda: torch.randn(2, 3, 20, generator=g), 2, n_steps)

    torch.testing.assert_close(run(None), run(10))
    strided = run(3)
    assert strided.shape == (2, 3, 20) and torch.isfinite(strided).all()

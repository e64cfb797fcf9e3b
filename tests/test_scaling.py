"""The compute-scaling study (``pidm-bench scaling``): its records, resumability after a kill,
the power-law trend, the override table and the one-line errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from pidm_bench.cli import main
from pidm_bench.core.registry import get_method
from pidm_bench.tuning.scaling import (
    SCALING_TABLE,
    configuration,
    cost_multiples,
    load_points,
    point_path,
    run_scaling,
)
from pidm_bench.tuning.scaling_report import fit_power_law, write_report

SYSTEM = "lorenz63"


@pytest.fixture
def count_fits(monkeypatch):
    """Count PIDM-DP's fits (the study's and any a test-split worker would make), and
    interrupt the one whose epochs equal ``crash_at_epochs`` as a kill would."""
    cls = get_method("pidm-dp")
    original = cls.fit
    state = {"fits": 0, "crash_at_epochs": None}

    def fit(self, data):
        if self.config["epochs"] == state["crash_at_epochs"]:
            raise KeyboardInterrupt
        state["fits"] += 1
        return original(self, data)

    monkeypatch.setattr(cls, "fit", fit)
    return state


def _run(out):
    return run_scaling(
        out,
        ["pidm-dp"],
        [SYSTEM],
        [1, 2],
        trials=2,
        profile="smoke",
        isolation="in-process",
        report=lambda _: None,
    )


def test_points_are_recorded_resumed_after_a_kill_and_never_redone(tmp_path, count_fits):
    out = tmp_path / "scaling"
    factor_2_epochs = SCALING_TABLE["smoke"]["pidm-dp"][2]["epochs"]
    count_fits["crash_at_epochs"] = factor_2_epochs
    with pytest.raises(KeyboardInterrupt):  # killed while training the 2x network
        _run(out)
    first = {s: point_path(out, "pidm-dp", SYSTEM, 1, s) for s in ("val", "id")}
    assert all(p.is_file() for p in first.values())
    assert not point_path(out, "pidm-dp", SYSTEM, 2, "val").exists()
    kept = {s: p.read_bytes() for s, p in first.items()}
    assert count_fits["fits"] == 1  # the test split loaded the network the validation point trained

    count_fits["crash_at_epochs"] = None
    study = _run(out)
    assert study.fits == count_fits["fits"] - 1 == 1  # only the 2x network: nothing redone
    assert {s: p.read_bytes() for s, p in first.items()} == kept  # nothing lost or rewritten
    points = load_points(out)
    assert sorted((p["factor"], p["split"]) for p in points) == [(1, "id"), (1, "val"), (2, "id"), (2, "val")]
    for p in points:
        assert p["trials"] == len(p["rmse_per_trial"]) == 2 and math.isfinite(p["rmse"]) and p["rmse"] > 0
        assert p["overrides"] == SCALING_TABLE["smoke"]["pidm-dp"][p["factor"]]
    val_1 = next(p for p in points if p["factor"] == 1 and p["split"] == "val")
    assert val_1["trial_indices"] == [8, 9]  # after the smoke profile's 8 early-stopping trajectories
    # one network per factor in the study's own cache, none anywhere else
    models = [p for p in (out / "cache" / "models").rglob("fit_info.json")]
    assert len(models) == 2

    again = _run(out)
    assert again.fits == 0 and count_fits["fits"] == 2  # a finished study does no work

    result = write_report(load_points(out), out, "smoke")
    assert (out / "scaling.svg").read_text().lstrip().startswith("<?xml")
    assert {(t["split"], tuple(t["factors"])) for t in result["trends"]} == {("id", (1, 2)), ("val", (1, 2))}
    assert len(result["extrapolations"]) == 1 and "extrapolation" in result["extrapolations"][0]["text"]
    assert json.loads((out / "summary.json").read_text())["points"]


def test_a_known_power_law_is_recovered_with_its_standard_error():
    factors = [1, 2, 4, 8]
    exact = fit_power_law(factors, [3.0 * f**-0.5 for f in factors])
    assert exact["a"] == pytest.approx(3.0) and exact["b"] == pytest.approx(-0.5)
    assert exact["b_se"] == pytest.approx(0.0, abs=1e-12) and exact["n"] == 4
    noise = np.array([0.05, -0.04, 0.03, -0.06])
    noisy = fit_power_law(factors, list(2.0 * np.array(factors) ** -0.3 * np.exp(noise)))
    reference = stats.linregress(np.log(factors), np.log(2.0) - 0.3 * np.log(factors) + noise)
    assert noisy["b"] == pytest.approx(reference.slope) and noisy["b_se"] == pytest.approx(reference.stderr)
    assert abs(noisy["b"] + 0.3) < 3 * noisy["b_se"]
    assert fit_power_law([1, 2], [4.0, 2.0])["b_se"] is None  # two points leave no residual freedom
    with pytest.raises(ValueError):
        fit_power_law([2, 2], [1.0, 1.5])


def _knob(method, config, key):
    if method == "csdi" and key == "sample_steps" and config[key] is None:
        return config["steps"]  # None: every one of the schedule's steps
    return config[key]


@pytest.mark.parametrize("method", ["pidm-dp", "csdi"])
def test_each_factor_moves_every_knob_toward_the_paper_and_costs_about_the_factor(method):
    base, paper = (configuration(method, SYSTEM, p, {}) for p in ("cpu", "paper"))
    rows = SCALING_TABLE["cpu"][method]
    assert rows[1] == {}  # 1x is the cpu profile itself
    keys = {k for overrides in rows.values() for k in overrides}
    previous = base
    for factor in sorted(rows):
        config = configuration(method, SYSTEM, "cpu", rows[factor])
        for key in keys:
            low, value, high = (np.asarray(_knob(method, c, key)) for c in (previous, config, paper))
            assert np.all(low <= value) and np.all(value <= high), (factor, key)
        multiples = cost_multiples(method, config, base)
        assert multiples["train"] == pytest.approx(factor, rel=0.03)
        assert factor * 0.8 <= multiples["sample"] <= factor * 1.03  # pidm-dp 8x: steps stop at 200
        previous = config


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--factors", "3"], "3 is not a budget factor of pidm-dp; choose from 1, 2"),
        (["--methods", "enkf"], "'enkf' is not in the scaling study"),
        (["--factors", "two"], "not a comma list of whole numbers"),
        (["--splits", "train"], "train"),
    ],
)
def test_a_bad_argument_is_one_line_before_any_work(tmp_path, capsys, args, expected):
    out = tmp_path / "scaling"
    try:
        code = main(["scaling", "--profile-base", "smoke", "--systems", SYSTEM, "--out", str(out), *args])
    except SystemExit as exc:  # argparse's own errors exit from the parser
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and expected in err and len(err.strip().splitlines()) == 1
    assert not (out / "points").exists()

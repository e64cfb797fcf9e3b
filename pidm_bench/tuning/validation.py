"""Scoring on validation only, shared by the tuner and the benchmarks/ scripts: a method at
the ``cpu`` profile with overrides, fitted or restored from the model cache under the key
an official run uses, the validation trajectories its early stopping did not see, and the
per-trial RMSE. Never the frozen test files."""

from __future__ import annotations

from typing import Any

import numpy as np

from pidm_bench.core.interface import Method
from pidm_bench.core.registry import get_entry, get_method
from pidm_bench.science import metrics
from pidm_bench.store.model_cache import fit_and_record
from pidm_bench.systems import System


def quiet_configuration(
    cls: type[Method], profile: str, system: System, overrides: dict[str, Any]
) -> dict[str, Any]:
    """``cls.configure(profile, system, overrides)`` with progress bars off where the method
    has the key (a key only some methods have: it is part of their fit identities)."""
    config = cls.configure(profile, system, overrides)
    if "progress" in config:
        config["progress"] = False
    return config


def fitted_cpu_method(name: str, system: System, overrides: dict[str, Any]) -> tuple[Method, dict[str, Any]]:
    """The method ``name`` at the ``cpu`` profile with ``overrides``, fitted (or loaded), and
    its fit record. Progress bars are off where the method has the key."""
    cls = get_method(name)
    method = cls(system, quiet_configuration(cls, "cpu", system, overrides))
    return method, fit_and_record(method, system.name, owner=get_entry(name).distribution, progress=False)


def held_out_trials(config: dict[str, Any], trials: int) -> list[int]:
    """val[n_val : n_val + trials]: validation trajectories that early stopping (the first
    ``n_val``) did not see; from 0 for methods without early stopping."""
    first = int(config.get("n_val", 0))
    return list(range(first, first + trials))


def rmse_per_trial(states: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """RMSE (paper eq. rmse) of each trial's reconstruction (B, L, D) against the truth."""
    return np.array([metrics.rmse(x, x_true) for x, x_true in zip(states, truth, strict=True)])


def validation_score(rmse: np.ndarray) -> float:
    """The tuner's objective: the mean over trials of the RMSE under the paper's scoring rule
    (non-finite -> 999, clipped), so one diverged trial ranks a configuration last without
    making the score NaN."""
    return float(np.mean([metrics.paper_score(float(r)) for r in rmse]))

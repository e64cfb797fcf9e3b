"""The compute-scaling study (issue 26, item 3): PIDM-DP and CSDI at 1x, 2x, 4x and 8x the
``cpu`` profile's budget, scored on validation and test trials, resumable point by point.

A budget factor is one row of ``SCALING_TABLE``: overrides of the base profile that move the
training epochs, the network's widths and the sampler's steps together, never backwards,
toward the paper's settings. The profiles, the tuned configurations and the leaderboard are
never changed: every point runs under its own overrides, with its own model cache
(``<out>/cache``: the 1x network is trained anew, never restored from the official cache or
a shipped checkpoint) and its own results folder (``<out>/runs``, read through the public
``pidm_bench.evaluate``).

A point is one (method, system, factor, split): 'val' is the validation trajectories that
early stopping did not see (``held_out_trials``, scored in this process with the network
the study fitted), a test split ('id', 'ood') is ``pidm_bench.evaluate`` on the frozen
trials in a worker, which loads that same network from the study's cache. Each point, once
done, is one JSON record ``<out>/points/<method>/<system>/x<factor>-<split>.json`` written
atomically; a rerun skips every point whose record matches its configuration, so a killed
study picks up where it stopped (the runner's own per-trial records also keep a test split
that was cut short).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from filelock import FileLock

from pidm_bench.core.errors import BenchError, UnknownNameError
from pidm_bench.core.registry import get_entry, get_method
from pidm_bench.data.api import load_validation_trials
from pidm_bench.data.batching import make_batch
from pidm_bench.data.paths import CACHE_ENV, cache_dir
from pidm_bench.data.splits import SPLITS, TEST_SPLITS
from pidm_bench.execution.api import evaluate, writable_dir
from pidm_bench.store.model_cache import fit_and_record
from pidm_bench.store.provenance import config_hash
from pidm_bench.store.results import SCORE
from pidm_bench.systems import get_system
from pidm_bench.tuning.study import _write_json
from pidm_bench.tuning.validation import held_out_trials, rmse_per_trial, validation_score

DEFAULT_OUT = Path("benchmarks") / "results" / "scaling"
DEFAULT_METHODS = ("pidm-dp", "csdi")
DEFAULT_SYSTEMS = ("lorenz63", "hyper5d")
DEFAULT_SPLITS = ("val", "id")
VALIDATION = "val"
STUDY_FILE = "study.json"

# How the cost of a pass grows with the network's width on this CPU: Lorenz-96's 24/48/96
# PIDM-DP network costs about 1.7x the 16/32/64 one per epoch and per step (docs/tuning.md,
# the cost probe), so cost ~ width^(ln 1.7 / ln 1.5) = width^1.31, not width^2 (at these
# widths the per-call overhead is a large share). CSDI's channels are assumed to scale alike.
WIDTH_COST_EXPONENT = math.log(1.7) / math.log(1.5)

# The budget factors: overrides of the base profile, each knob moving toward the paper and
# never back; the nominal cost multiples (``cost_multiples``) land within 2% of the factor
# for training and sampling alike, except where a knob reaches its ceiling (stated).
# Reasons, knob by knob:
# * pidm-dp widths 16/32/64 -> 24/48/96 -> 32/64/128 -> 48/96/192: multiples of the 8
#   GroupNorm groups (and of the 4 heads) on the way to the paper's 64/128/256; the first
#   two steps are the tuning study's own choices. Epochs 30 -> 35 -> 48 -> 56 (paper 80)
#   make up the rest of the training factor; steps 125 -> 150 -> 200 -> 200: the brief's
#   ceiling of 200 strided steps (the paper samples all 1000), so 8x samples at 6.8x.
#   time_dim stays 64 (one small MLP per step; the paper's 128 belongs with its widths),
#   lr, batch and patience stay tuned: the study varies the budget, not the optimiser.
# * csdi channels 32 -> 48 -> 64 (the reference's) -> 64 and residual layers 1 -> 1 -> 1 ->
#   2 (reference 4): a layer is an exactly linear cost, added once the channels are the
#   reference's; epochs 25 -> 30 -> 40 -> 40 (reference 200), strided sampler steps
#   25 -> 30 -> 40 -> 40 (reference: all 50). Samples stay 2 and windows 50 steps (the
#   tuned ones): the reference's 100 samples and 1000-step windows alone are 50x the
#   sampling and 20x the training tokens, beyond any factor here.
SCALING_TABLE: dict[str, dict[str, dict[int, dict[str, Any]]]] = {
    "cpu": {
        "pidm-dp": {
            1: {},
            2: {"widths": [24, 48, 96], "epochs": 35, "steps": 150},
            4: {"widths": [32, 64, 128], "epochs": 48, "steps": 200},
            8: {"widths": [48, 96, 192], "epochs": 56, "steps": 200},
        },
        "csdi": {
            1: {},
            2: {"channels": 48, "epochs": 30, "sample_steps": 30},
            4: {"channels": 64, "epochs": 40, "sample_steps": 40},
            8: {"channels": 64, "layers": 2, "epochs": 40, "sample_steps": 40},
        },
    },
    # the smoke profile's factors, for the tests: twice the epochs, nothing else
    "smoke": {
        "pidm-dp": {1: {}, 2: {"epochs": 4}},
        "csdi": {1: {}, 2: {"epochs": 8}},
    },
}


def _width_cost(width: float) -> float:
    return float(width) ** WIDTH_COST_EXPONENT


def nominal_cost(method: str, config: dict[str, Any]) -> dict[str, float]:
    """The cost model of one configuration, in arbitrary units: 'train' per fit, 'sample'
    per reconstructed trajectory. PIDM-DP: epochs x training trajectories x width cost;
    sampler steps (all T for the 'ddpm' sampler) x width cost. CSDI: epochs x training
    tokens (trajectories x windows x window length) x layers x channel cost; samples x
    sampler steps (all T when None) x layers x channel cost. Linear in the tokens, so the
    attention over the paper's 1000-step windows makes its multiple a lower bound."""
    c = config
    if method == "pidm-dp":
        width = _width_cost(c["widths"][0])
        steps = c["T"] if c["sampler"] == "ddpm" else c["steps"]
        return {"train": c["epochs"] * c["n_train"] * width, "sample": steps * width}
    if method == "csdi":
        width = c["layers"] * _width_cost(c["channels"])
        tokens = c["n_train"] * c["windows_per_traj"] * c["window"]
        steps = c["steps"] if c["sample_steps"] is None else c["sample_steps"]
        return {"train": c["epochs"] * tokens * width, "sample": c["n_samples"] * steps * width}
    raise UnknownNameError("scaling method", method, list(DEFAULT_METHODS))


def cost_multiples(method: str, config: dict[str, Any], base: dict[str, Any]) -> dict[str, float]:
    """``config``'s nominal training and sampling cost as multiples of ``base``'s."""
    cost, unit = nominal_cost(method, config), nominal_cost(method, base)
    return {k: round(cost[k] / unit[k], 3) for k in cost}


def configuration(method: str, system: str, profile: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """The method's configuration at ``profile`` on ``system`` with ``overrides``."""
    return get_method(method).configure(profile, get_system(system), overrides)


def paper_multiples(method: str, system: str, base_profile: str = "cpu") -> dict[str, float]:
    """What multiple of the base profile's budget the paper's setting is, by the cost model."""
    return cost_multiples(
        method, configuration(method, system, "paper", {}), configuration(method, system, base_profile, {})
    )


def factor_overrides(profile: str, method: str, factor: int) -> dict[str, Any]:
    """The overrides of ``factor`` for ``method`` over ``profile``; a one-line error if the
    table has no such row."""
    if profile not in SCALING_TABLE:
        raise BenchError(f"--profile-base {profile}: the scaling table has {', '.join(SCALING_TABLE)}")
    rows = SCALING_TABLE[profile]
    if method not in rows:
        raise BenchError(f"--methods: {method!r} is not in the scaling study; choose from {', '.join(rows)}")
    if factor not in rows[method]:
        factors = ", ".join(str(f) for f in rows[method])
        raise BenchError(f"--factors: {factor} is not a budget factor of {method}; choose from {factors}")
    return rows[method][factor]


def point_path(out: Path, method: str, system: str, factor: int, split: str) -> Path:
    return Path(out) / "points" / method / system / f"x{factor}-{split}.json"


def _identity(
    method: str, system: str, factor: int, split: str, profile: str, trials: int, overrides: dict[str, Any]
) -> dict[str, Any]:
    """What a point's record must match to count as done (a changed table row or trial
    count makes it a new point)."""
    return {
        "method": method,
        "system": system,
        "factor": factor,
        "split": split,
        "profile_base": profile,
        "trials": trials,
        "overrides": overrides,
    }


def load_point(path: Path, identity: dict[str, Any]) -> dict[str, Any] | None:
    """The record at ``path`` if it is whole and is the point ``identity``; else None."""
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or any(record.get(k) != v for k, v in identity.items()):
        return None
    return record


def load_points(out: Path) -> list[dict[str, Any]]:
    """Every point record under ``out`` (whole ones only), in a stable order."""
    records = []
    for path in sorted((Path(out) / "points").glob("*/*/x*-*.json")):
        try:
            records.append(json.loads(path.read_text()))
        except (OSError, ValueError):
            continue
    return records


@contextmanager
def _own_cache(out: Path) -> Iterator[Path]:
    """Make ``<out>/cache`` this process's model cache (and its workers', through the run
    spec) for the block. Its ``trajectories`` folder links to the usual cache's: training
    data are regenerated from seeds and checked against the manifest's hashes, so sharing
    them changes no result; the models are the study's own."""
    shared = cache_dir() / "trajectories"
    own = Path(out).resolve() / "cache"
    own.mkdir(parents=True, exist_ok=True)
    link = own / "trajectories"
    if not link.exists() and not link.is_symlink():
        shared.mkdir(parents=True, exist_ok=True)
        link.symlink_to(shared.resolve(), target_is_directory=True)
    before = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(own)
    try:
        yield own
    finally:
        if before is None:
            os.environ.pop(CACHE_ENV, None)
        else:
            os.environ[CACHE_ENV] = before


def _started_at(out: Path, profile: str) -> float:
    """When the study in ``out`` began (kept in ``study.json``): networks fitted in its
    cache since then load, anything older (or shipped) is fitted anew."""
    path = Path(out) / STUDY_FILE
    try:
        return float(json.loads(path.read_text())["started_at"])
    except (OSError, ValueError, KeyError, TypeError):
        started = time.time()
        _write_json(path, {"started_at": started, "profile_base": profile})
        return started


class Study:
    """One scaling study in ``out``: ``run_group`` computes the points of one network unless
    their records are there."""

    def __init__(self, out: Path, profile: str, trials: int, isolation: str | None = None) -> None:
        self.out, self.profile, self.trials, self.isolation = Path(out), profile, trials, isolation
        self.started_at = _started_at(self.out, profile)
        self.fits = 0  # networks trained by this process (the resumability tests count them)
        self._validation: dict[str, Any] = {}

    def _fitted(
        self, method: str, system: str, overrides: dict[str, Any]
    ) -> tuple[Any, dict[str, Any], float]:
        """The method fitted (or loaded from the study's cache), its fit record and CPU-s."""
        cls = get_method(method)
        model = cls(get_system(system), configuration(method, system, self.profile, overrides))
        model.progress = False  # as a worker sets it: progress is no part of the fit identity
        cpu = time.process_time()
        info = fit_and_record(
            model, system, owner=get_entry(method).distribution, progress=False, refit_before=self.started_at
        )
        self.fits += not info.get("cached", False)
        return model, info, time.process_time() - cpu

    def _validation_point(self, model: Any, system: str) -> dict[str, Any]:
        if system not in self._validation:
            self._validation[system] = load_validation_trials(system)
        val = self._validation[system]
        held_out = held_out_trials(model.config, self.trials)
        if held_out[-1] >= SPLITS[VALIDATION].size:
            raise BenchError(
                f"--trials {self.trials}: {model.name} holds val[:{held_out[0]}] for early stopping, "
                f"so at most {SPLITS[VALIDATION].size - held_out[0]} validation trials are left"
            )
        cpu = time.process_time()
        states = model.reconstruct(make_batch(val, held_out)).states
        per_trajectory = (time.process_time() - cpu) / len(held_out)
        rmse = rmse_per_trial(states, val.states[held_out])
        return {
            "trial_indices": held_out,
            "rmse_per_trial": [round(float(r), 5) for r in rmse],
            "rmse": round(validation_score(rmse), 5),
            "reconstruct_cpu_s_per_trajectory": round(per_trajectory, 4),
        }

    def _test_point(
        self, method: str, system: str, factor: int, split: str, overrides: dict[str, Any]
    ) -> dict[str, Any]:
        frame = evaluate(
            method,
            systems=[system],
            splits=[split],
            trials=self.trials,
            profile=self.profile,
            overrides=overrides,
            results_dir=self.out / "runs",
            label=f"{method}-x{factor}",
            progress=False,
            isolation=self.isolation,
            workers=1,
        )
        frame = frame.sort_values("trial")
        return {
            "trial_indices": [int(t) for t in frame["trial"]],
            "rmse_per_trial": [round(float(r), 5) for r in frame["m.rmse"]],
            "rmse": round(float(frame[SCORE].mean()), 5),
            "statuses": {str(k): int(v) for k, v in frame["status"].value_counts().items()},
            "reconstruct_wall_s_per_trajectory": round(float(frame["t.reconstruct_seconds"].mean()), 4),
        }

    def run_group(
        self, method: str, system: str, factor: int, splits: list[str], report: Callable[[str], None]
    ) -> list[dict[str, Any]]:
        """Every pending split of (method, system, factor): one fit (or load) for all of them.
        A lock per group keeps two studies in one folder from computing a point twice."""
        overrides = factor_overrides(self.profile, method, factor)
        paths = {s: point_path(self.out, method, system, factor, s) for s in splits}
        identities = {
            s: _identity(method, system, factor, s, self.profile, self.trials, overrides) for s in splits
        }
        paths[splits[0]].parent.mkdir(parents=True, exist_ok=True)
        with FileLock(str(paths[splits[0]].parent / f"x{factor}.lock")):
            pending = [s for s in splits if load_point(paths[s], identities[s]) is None]
            if not pending:
                return []
            wall = time.perf_counter()
            model, info, fit_cpu = self._fitted(method, system, overrides)
            config = model.config
            base = configuration(method, system, self.profile, {})
            fit = {
                "fitted": not info.get("cached", False),
                "fit_cpu_s": round(fit_cpu, 1),
                "fit_seconds": info.get("fit_seconds"),
                "epochs_run": (info.get("facts") or {}).get("epochs_run"),
                "best_val_loss": (info.get("facts") or {}).get("best_val_loss"),
                "parameters": model.parameter_count(),
                "model_key": config_hash(model.fit_identity()),
            }
            written = []
            for split in pending:
                start = time.perf_counter()
                if split == VALIDATION:
                    scored = self._validation_point(model, system)
                else:
                    scored = self._test_point(method, system, factor, split, overrides)
                record = {
                    **identities[split],
                    **scored,
                    **fit,
                    "cost_multiples": cost_multiples(method, config, base),
                    "point_wall_s": round(time.perf_counter() - start, 1),
                    "group_wall_s": round(time.perf_counter() - wall, 1),
                    "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                }
                _write_json(paths[split], record)
                seconds = record["point_wall_s"]
                report(f"{method} {system} x{factor} {split}: RMSE {record['rmse']:.4g} ({seconds:.0f} s)")
                written.append(record)
            return written


def check_splits(splits: list[str]) -> list[str]:
    for split in splits:
        if split not in (VALIDATION, *TEST_SPLITS):
            raise UnknownNameError("split", split, [VALIDATION, *TEST_SPLITS])
    return splits


def run_scaling(
    out: Path = DEFAULT_OUT,
    methods: list[str] | tuple[str, ...] = DEFAULT_METHODS,
    systems: list[str] | tuple[str, ...] = DEFAULT_SYSTEMS,
    factors: list[int] | tuple[int, ...] = (1, 2),
    *,
    splits: list[str] | tuple[str, ...] = DEFAULT_SPLITS,
    trials: int = 30,
    profile: str = "cpu",
    isolation: str | None = None,
    report: Callable[[str], None] = print,
) -> Study:
    """Compute every pending point of methods x systems x factors x splits, cheapest factor
    first, and return the study (``fits`` counts the networks trained). Every argument is
    checked before any work, each problem one line."""
    for system in systems:
        get_system(system)
    check_splits(list(splits))
    if not 1 <= trials <= SPLITS["id"].size:
        raise BenchError(f"--trials {trials}: give a number of trials from 1 to {SPLITS['id'].size}")
    for method in methods:
        for factor in factors:
            factor_overrides(profile, method, factor)
    out = writable_dir(Path(out), "--out")
    with _own_cache(out):
        study = Study(out, profile, trials, isolation)
        for factor in sorted(factors):
            for system in systems:
                for method in methods:
                    study.run_group(method, system, factor, list(splits), report)
    return study

"""One tuning study: K optuna trials of a method on one system, each a fit on the training
split and a score on held-out validation trials, under the CPU-time caps of ``budget``.

Sampler: multivariate TPE (seeded; its first ``STARTUP_TRIALS`` trials are random), with
the caps as a constraint: a trial over a cap is stopped, recorded as 'over_cap', reported
to optuna as pruned with its excess over the cap as the constraint violation, so the
sampler models where the caps lie and ranks a small excess above a large one. Pruner: the
median rule on the per-epoch validation loss. The best configuration is chosen among the
complete trials only, which are within both caps.
The record (``<out>/<method>-<system>.json``) is rewritten after every trial, with
``finished`` false until the last: a killed study is rerun from scratch with the same seed
(the optuna storage is in memory), and repeats the same trials where the caps decided the
same way.
"""

from __future__ import annotations

import json
import os
import platform
import time
import traceback
import warnings
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from pidm_bench.core.errors import BenchError
from pidm_bench.core.interface import Method
from pidm_bench.core.registry import get_method
from pidm_bench.core.search_space import Spec, describe, space_for, suggest
from pidm_bench.data.api import load_validation_trials
from pidm_bench.data.batching import make_batch, make_training_data
from pidm_bench.store.provenance import config_hash
from pidm_bench.systems import System, get_system
from pidm_bench.tuning.budget import FIT_CAP_CPU_S, RECONSTRUCT_CAP_CPU_S, EpochMonitor, OverCap, cpu_limit
from pidm_bench.tuning.validation import (
    held_out_trials,
    quiet_configuration,
    rmse_per_trial,
    validation_score,
)

STARTUP_TRIALS = 6  # random trials before TPE models the results (of 16)
PRUNER_STARTUP_TRIALS = 4  # trials that finish before any is pruned
PRUNER_WARMUP_EPOCHS = 5  # epochs a trial always runs before it may be pruned
VALIDATION_TRIALS = 12
EXCESS_ATTR = "over_cap_excess"  # the trial's user attribute that the constraint reads


def cap_violation(trial: Any) -> list[float]:
    """TPE's constraint: the trial's excess over its CPU cap (0: within both caps)."""
    return [float(trial.user_attrs.get(EXCESS_ATTR, 0.0))]


@dataclass
class TrialRecord:
    """What a study keeps of one trial. ``state``: 'complete', 'pruned', 'over_cap' (with
    ``over_cap`` 'fit' or 'reconstruct') or 'failed'. CPU seconds are the trial process's;
    ``fit_cpu_s`` includes loading the training split and building the model, ``cpu_s`` is
    the whole trial (the untrained network's reconstruction check included)."""

    number: int
    overrides: dict[str, Any]
    state: str = "running"
    score: float | None = None
    rmse_per_trial: list[float] | None = None
    fit_cpu_s: float | None = None
    reconstruct_cpu_s_per_trajectory: float | None = None
    over_cap: str | None = None
    over_cap_excess: float | None = None
    projected_fit_cpu_s: float | None = None
    epochs_run: int | None = None
    best_val_loss: float | None = None
    val_loss_per_epoch: list[float] = field(default_factory=list)
    n_parameters: int | None = None
    error: str | None = None
    cpu_s: float | None = None
    wall_s: float | None = None


def _rounded(value: float | None, digits: int = 3) -> float | None:
    return None if value is None else round(float(value), digits)


class Study:
    """The trials of ``method_name`` on ``system`` at ``profile`` overridden by ``space``."""

    def __init__(
        self,
        method_name: str,
        system: System,
        space: dict[str, Spec],
        profile: str = "cpu",
        val_trials: int = VALIDATION_TRIALS,
        fit_cap: float = FIT_CAP_CPU_S,
        reconstruct_cap: float = RECONSTRUCT_CAP_CPU_S,
    ) -> None:
        self.cls = get_method(method_name)
        self.system, self.space, self.profile = system, space, profile
        self.val_trials, self.fit_cap, self.reconstruct_cap = val_trials, fit_cap, reconstruct_cap
        self.val = load_validation_trials(system.name)
        self.records: list[TrialRecord] = []

    def configuration(self, overrides: dict[str, Any]) -> dict[str, Any]:
        return quiet_configuration(self.cls, self.profile, self.system, overrides)

    def reconstruct(self, method: Method, held_out: list[int]) -> tuple[Any, float]:
        """States of the validation trials ``held_out`` and their CPU seconds per trajectory,
        within the reconstruction cap (else ``OverCap``)."""
        batch = make_batch(self.val, held_out)
        start = time.process_time()
        with cpu_limit(self.reconstruct_cap * len(held_out), "reconstruct"):
            states = method.reconstruct(batch).states
        return states, (time.process_time() - start) / len(held_out)

    def objective(self, trial: Any) -> float:
        """Fit and score one suggested configuration; raises ``TrialPruned`` for a pruned or
        over-cap trial (what the record says tells them apart). A network costs the same to
        sample untrained, so its reconstruction cap is checked before it is trained."""
        import optuna

        record = TrialRecord(trial.number, suggest(trial, self.space))
        self.records.append(record)
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            config = self.configuration(record.overrides)
            held_out = held_out_trials(config, self.val_trials)
            untrained = self.cls(self.system, config)
            if untrained.parameter_count() is not None:
                self.reconstruct(untrained, held_out)
            start = time.process_time()
            monitor = EpochMonitor(trial, config.get("epochs"), self.fit_cap, start)
            data = make_training_data(self.system.name, progress=False)
            data.monitor = monitor
            try:
                with cpu_limit(self.fit_cap, "fit"):
                    method = self.cls(self.system, config)
                    facts = method.fit(data) or {}
            finally:
                record.fit_cpu_s = _rounded(time.process_time() - start, 2)
                record.val_loss_per_epoch = [round(v, 6) for v in monitor.val_losses]
            record.epochs_run = facts.get("epochs_run")
            record.best_val_loss = _rounded(facts.get("best_val_loss"), 6)
            record.n_parameters = method.parameter_count()
            states, per_trajectory = self.reconstruct(method, held_out)
            record.reconstruct_cpu_s_per_trajectory = _rounded(per_trajectory)
            rmse = rmse_per_trial(states, self.val.states[held_out])
            record.rmse_per_trial = [round(float(r), 4) for r in rmse]
            record.score = round(validation_score(rmse), 5)
            record.state = "complete"
            return record.score
        except OverCap as exc:
            record.state, record.over_cap = "over_cap", exc.phase
            record.projected_fit_cpu_s = _rounded(exc.projected, 1)
            record.over_cap_excess = _rounded(exc.excess)
            trial.set_user_attr(EXCESS_ATTR, exc.excess)
            raise optuna.TrialPruned(str(exc)) from None
        except optuna.TrialPruned:
            record.state = "pruned"
            raise
        except Exception as exc:
            record.state = "failed"
            record.error = "".join(traceback.format_exception_only(type(exc), exc)).strip()
            raise
        finally:
            record.cpu_s = round(time.process_time() - cpu, 1)
            record.wall_s = round(time.perf_counter() - wall, 1)

    def best(self) -> TrialRecord | None:
        """The complete trial (within both caps) of the lowest validation score."""
        complete = [r for r in self.records if r.state == "complete"]
        return min(complete, key=lambda r: r.score) if complete else None


def _write_json(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` atomically (a temporary file renamed into place)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = path.with_name(f".{path.name}.{os.getpid()}.partial")
    staging.write_text(json.dumps(payload, indent=1) + "\n")
    staging.replace(path)


def run_study(
    method_name: str,
    system_name: str,
    trials: int,
    out: Path,
    profile: str = "cpu",
    seed: int = 0,
    space: dict[str, Spec] | None = None,
    val_trials: int = VALIDATION_TRIALS,
    fit_cap: float = FIT_CAP_CPU_S,
    reconstruct_cap: float = RECONSTRUCT_CAP_CPU_S,
) -> dict[str, Any]:
    """Run ``trials`` trials of ``method_name`` on ``system_name`` (``space``: the method's
    declared one) and write the study to ``out/<method>-<system>.json``; returns it."""
    import optuna
    import torch

    system = get_system(system_name)
    cls = get_method(method_name)
    space = space_for(cls, system) if space is None else space
    if not space:
        raise BenchError(
            f"{method_name} declares no search space (it is not tuned, or it takes another "
            "method's profile: pure-ai and ddpm-prior take pidm-dp's); "
            "tune pidm-dp, csdi, gru-ode, esn, sda or 4dvar"
        )
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the caps are CPU seconds of one core
    study = Study(method_name, system, space, profile, val_trials, fit_cap, reconstruct_cap)
    with warnings.catch_warnings():
        # multivariate and constraints_func are flagged experimental, and optuna 5 deprecates
        # constraints_func for Trial.set_constraint, which optuna 3.4 (our floor) lacks
        warnings.simplefilter("ignore", category=optuna.exceptions.ExperimentalWarning)
        warnings.simplefilter("ignore", category=FutureWarning)
        sampler = optuna.samplers.TPESampler(
            seed=seed, n_startup_trials=STARTUP_TRIALS, multivariate=True, constraints_func=cap_violation
        )
    pruner = optuna.pruners.MedianPruner(
        n_startup_trials=PRUNER_STARTUP_TRIALS, n_warmup_steps=PRUNER_WARMUP_EPOCHS
    )
    opt = optuna.create_study(direction="minimize", sampler=sampler, pruner=pruner)
    path = Path(out) / f"{method_name}-{system_name}.json"
    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    cpu0, wall0 = time.process_time(), time.time()

    def payload(finished: bool) -> dict[str, Any]:
        best = study.best()
        return {
            "method": method_name,
            "method_version": cls.version,
            "system": system_name,
            "profile": profile,
            "trials": trials,
            "finished": finished,
            "sampler": {
                "name": "TPESampler",
                "seed": seed,
                "n_startup_trials": STARTUP_TRIALS,
                "multivariate": True,
                "constraint": "excess over the CPU cap (0 within)",
            },
            "pruner": {
                "name": "MedianPruner",
                "n_startup_trials": PRUNER_STARTUP_TRIALS,
                "n_warmup_steps": PRUNER_WARMUP_EPOCHS,
                "step": "epoch",
                "value": "validation loss of the method's own training loop",
            },
            "caps": {"fit_cpu_s": fit_cap, "reconstruct_cpu_s_per_trajectory": reconstruct_cap},
            "score": "mean over the validation trials of the RMSE (physical units, paper scoring)",
            "validation_trials": held_out_trials(study.configuration({}), val_trials),
            "search_space": describe(space),
            "profile_config_hash": config_hash(study.configuration({})),
            "best": None
            if best is None
            else {"number": best.number, "overrides": best.overrides, "score": best.score},
            "cpu_s": round(time.process_time() - cpu0, 1),
            "wall_s": round(time.time() - wall0, 1),
            "started": started,
            "host": {"machine": platform.machine(), "processor": platform.processor(), "torch_threads": 1},
            "optuna": optuna.__version__,
            "records": [asdict(r) for r in study.records],
        }

    def progress(_study: Any, _trial: Any) -> None:
        r = study.records[-1]
        score = "-" if r.score is None else f"{r.score:.4g}"
        print(
            f"{method_name} {system_name} trial {r.number}: {r.state}"
            + (f" ({r.over_cap})" if r.over_cap else "")
            + f", score {score}, fit {r.fit_cpu_s} CPU-s, {json.dumps(r.overrides)}",
            flush=True,
        )
        _write_json(path, payload(finished=False))

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=optuna.exceptions.ExperimentalWarning)
            opt.optimize(study.objective, n_trials=trials, catch=(Exception,), callbacks=[progress])
    finally:
        torch.set_num_threads(threads)
    result = payload(finished=True)
    _write_json(path, result)
    result["path"] = str(path)
    return result


def summary_line(result: dict[str, Any]) -> str:
    """One line naming the best in-cap configuration of a study (or that none was in cap)."""
    states = [r["state"] for r in result["records"]]
    counts = ", ".join(f"{s} {states.count(s)}" for s in sorted(set(states)))
    best = result["best"]
    head = f"{result['method']} on {result['system']}: {len(states)} trials ({counts}); "
    if best is None:
        return head + "no trial within the caps"
    compact = {k: json.dumps(v, separators=(",", ":")) for k, v in best["overrides"].items()}
    overrides = " ".join(f"--set {k}={v}" for k, v in compact.items())
    return head + f"best trial {best['number']}, validation score {best['score']:.4g}: {overrides}"

"""The Python API: score a method on the frozen trials and get its per-trial results back.
The command line is built on it (``pidm-bench run`` is ``evaluate`` plus a printed table).

    import pidm_bench

    frame = pidm_bench.evaluate("enkf", systems=["lorenz63"], splits=["id"], trials=5)
    frame = pidm_bench.evaluate(MyMethod, profile="smoke")  # a Method subclass or instance
    frame = pidm_bench.evaluate(["esn", "gru-ode"], workers=2)  # one pool for both

``method`` is a registered name, a ``Method`` subclass, or an instance (its class, with its
configuration applied to every system). A class that can be imported by name runs in a
worker process like a registered plugin; one defined in ``__main__`` or inside a function
cannot be imported there and runs in this process (``isolation='in-process'``, recorded as
such). The result is one row per trial (its latest attempt) with the metrics as ``m.*``
columns and the timing as ``t.*`` columns; ``frame.attrs["counts"]`` holds what this call
did per system (ok, diverged, failed, skipped, retried).
"""

from __future__ import annotations

import re
import tempfile
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import pandas as pd

from pidm_bench.core.errors import BenchError, UnknownNameError
from pidm_bench.core.interface import DEFAULT_PROFILE, PROFILES, Method
from pidm_bench.core.kinds import IN_PROCESS, ISOLATIONS, PROCESS, SANDBOX, Isolation
from pidm_bench.data.paths import cache_dir, datasets_dir
from pidm_bench.data.private import private_results_dir
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, get_protocol
from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.execution.runner import run_all
from pidm_bench.execution.spec import DEFAULT_RETRIES, RunSpec
from pidm_bench.isolation.limits import DEFAULT_MEMORY_MB
from pidm_bench.store.results import DEFAULT_RESULTS, latest, load_records, records_frame, results_file
from pidm_bench.systems import ALL_SYSTEM_NAMES, SUITES

MethodLike = str | type[Method] | Method
# the devices a run can name (``check_device`` says whether this machine has it)
DEVICE_PATTERN = re.compile(r"cpu|cuda(:\d+)?")


def check_device(device: str) -> None:
    """``cpu``, or a CUDA device this machine has; otherwise a one-line error (torch is
    imported only when a GPU is asked for)."""
    if not DEVICE_PATTERN.fullmatch(device):
        raise BenchError(f"{device!r} is not a device; use cpu, cuda or cuda:N")
    if device == "cpu":
        return
    import torch

    if not torch.cuda.is_available():
        raise BenchError(f"--device {device}: CUDA is not available on this machine; use --device cpu")
    index = int(device.partition(":")[2] or 0)
    if index >= torch.cuda.device_count():
        raise BenchError(
            f"--device {device}: this machine has {torch.cuda.device_count()} CUDA device(s); "
            f"use cuda:0 .. cuda:{torch.cuda.device_count() - 1}"
        )


def writable_dir(path: Path, flag: str) -> Path:
    """``path`` as a folder this process can write into (made if missing), or a one-line
    error naming the flag and the fix."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise BenchError(f"{flag} {path} is a file, not a folder; give a folder path")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-check-"):
            pass
    except OSError as exc:
        raise BenchError(
            f"{flag} {path} is not writable ({exc.strerror or exc}); choose a folder you can write to"
        ) from None
    return path


def _names(
    value: str | list[str],
    valid: tuple[str, ...],
    kind: str,
    suites: dict[str, tuple[str, ...]] | None = None,
) -> list[str]:
    """``value`` (a name or a list of them) as a list of names, a suite's name standing for
    its members (``all`` for every valid name unless ``suites`` says otherwise), each checked."""
    suites = suites or {"all": valid}
    names = [n for item in ([value] if isinstance(value, str) else value) for n in suites.get(item, [item])]
    for name in names:
        if name not in valid:
            raise UnknownNameError(kind, name, [*valid, *suites])
    return names


def _importable(cls: type) -> bool:
    return cls.__module__ != "__main__" and "<locals>" not in cls.__qualname__


def resolve_method(method: MethodLike, profile: str) -> tuple[str, str, dict[str, Any], type[Method] | None]:
    """What the runner needs of ``method``: the name or ``module:Class`` it loads, the
    results label, configuration overrides (an instance's configuration) and, for a class
    that cannot be imported by name, the class itself (to run in this process)."""
    from pidm_bench.core.registry import get_entry

    if isinstance(method, str):
        get_entry(method)
        return method, method, {}, None
    instance = method if isinstance(method, Method) else None
    cls = type(method) if instance is not None else method
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise BenchError(f"evaluate takes a method name, a Method subclass or instance, not {method!r}")
    if not cls.name:
        raise BenchError(f"{cls.__qualname__} has no name; set the class attribute name")
    overrides = {}
    if instance is not None:
        keys = set(cls.setting_keys(profile))
        overrides = {k: v for k, v in instance.config.items() if k in keys}
    target = f"{cls.__module__}:{cls.__qualname__}"
    return target, cls.name, overrides, (None if _importable(cls) else cls)


def run_spec(
    method: MethodLike,
    systems: str | list[str] = "all",
    splits: str | list[str] = "all",
    trials: int | None = None,
    profile: str = DEFAULT_PROFILE,
    *,
    protocol: str = DEFAULT_PROTOCOL,
    overrides: dict[str, Any] | None = None,
    results_dir: Path = DEFAULT_RESULTS,
    device: str = "cpu",
    isolation: Isolation | None = None,
    timeout_s: float | None = None,
    fit_timeout_s: float | None = None,
    memory_limit_mb: int | None = DEFAULT_MEMORY_MB,
    retries: int = DEFAULT_RETRIES,
    batch_size: int | None = None,
    label: str | None = None,
    progress: bool = True,
    save_reconstructions: bool = False,
    save_samples: bool = False,
    retrain: bool = False,
) -> RunSpec:
    """A validated ``RunSpec``: every argument checked up front, each problem one line."""
    from pidm_bench.data.splits import SPLITS
    from pidm_bench.isolation import sandbox

    if profile not in PROFILES:
        raise UnknownNameError("profile", profile, list(PROFILES))
    target, name, instance_overrides, in_process_class = resolve_method(method, profile)
    if trials is not None and not 1 <= trials <= SPLITS["id"].size:
        raise BenchError(f"trials={trials}: give a number of trials from 1 to {SPLITS['id'].size}")
    get_protocol(protocol)
    check_device(device)
    if in_process_class is not None and isolation not in (None, IN_PROCESS):
        raise BenchError(
            f"{in_process_class.__qualname__} cannot be imported by a worker (it is defined in __main__ or "
            f"a function); define it in a module, or use isolation={IN_PROCESS!r}"
        )
    isolation = isolation or (IN_PROCESS if in_process_class is not None else PROCESS)
    if isolation not in ISOLATIONS:  # a caller from untyped code
        raise UnknownNameError("isolation", str(isolation), list(ISOLATIONS))
    if isolation == SANDBOX:
        sandbox.require()
    for value, what in ((batch_size, "batch_size"), (retries + 1, "retries + 1")):
        if value is not None and value < 1:
            raise BenchError(f"{what} must be at least 1")
    results_dir = private_results_dir(Path(results_dir))  # a private test set's records never mix
    spec = RunSpec(
        method=target,
        systems=_names(systems, ALL_SYSTEM_NAMES, "system", SUITES),
        splits=_names(splits, TEST_SPLITS, "split"),
        trials=trials,
        profile=profile,
        device=device,
        results_dir=writable_dir(Path(results_dir), "--results").resolve(),
        protocol=protocol,
        overrides={**instance_overrides, **(overrides or {})},
        batch_size=batch_size,
        label=label or (name if name != target else None),
        progress=progress,
        timeout_s=timeout_s,
        fit_timeout_s=fit_timeout_s,
        memory_limit_mb=memory_limit_mb,
        retries=retries,
        isolation=isolation,
        method_class=in_process_class,
        save_reconstructions=save_reconstructions,
        save_samples=save_samples,
        retrain=retrain,
        datasets_path=str(datasets_dir().resolve()),
        cache_path=str(cache_dir().resolve()),
    )
    _check_results_files(spec)
    return spec


def _check_results_files(spec: RunSpec) -> None:
    """Every results file ``spec`` appends to can be written: a one-line error now, not a
    traceback once the method has run (a folder where the file should be, a read-only file
    or method folder)."""
    for system in spec.systems:
        for split in spec.splits:
            path = results_file(spec.results_dir, spec.profile, spec.name, system, split, spec.protocol)
            writable_dir(path.parent, "--results")
            if not path.exists():
                continue
            try:
                with open(path, "a", encoding="utf-8"):  # opened, not written: the file is unchanged
                    pass
            except OSError as exc:
                raise BenchError(
                    f"--results: {path} cannot be written ({exc.strerror or exc}); "
                    "fix or remove it, or choose another --results folder"
                ) from None


def results_of(spec: RunSpec) -> pd.DataFrame:
    """The per-trial results of ``spec``'s method on its conditions: the latest attempt of
    each trial of the latest configuration, as the leaderboard counts them."""
    records = [
        r
        for r in load_records(spec.results_dir, spec.profile, spec.protocol)
        if r["method"] == spec.name
        and r["system"] in spec.systems
        and r["split"] in spec.splits
        and r["protocol"] == spec.protocol
        and (spec.trials is None or r["trial"] < spec.trials)
    ]
    return latest(records_frame(records)).reset_index(drop=True)


def evaluate(
    method: MethodLike | list[MethodLike],
    systems: str | list[str] = "all",
    splits: str | list[str] = "all",
    trials: int | None = None,
    profile: str = DEFAULT_PROFILE,
    *,
    workers: int | None = None,
    executor: Executor | None = None,
    **options: Any,
) -> pd.DataFrame:
    """Run ``method`` on the frozen trials (finished trials are skipped) and return its
    per-trial results; ``options`` are those of ``run_spec``. ``frame.attrs["counts"]``
    holds what the call did per system. Given a list of methods, they run as one pool of
    (method, system) tasks, so a worker never idles while any method has a system left
    (``pidm-bench run --method a,b``), and the counts are by method, then system; list a
    method whose training others reuse (pidm-dp before pure-ai and ddpm-prior) first."""
    methods = method if isinstance(method, list) else [method]
    specs = [run_spec(m, systems, splits, trials, profile, **options) for m in methods]
    counts = run_all(specs, executor=executor, workers=workers)
    frame = pd.concat([results_of(spec) for spec in specs], ignore_index=True)
    frame.attrs["counts"] = counts if isinstance(method, list) else counts[specs[0].name]
    where = Path(specs[0].results_dir) / specs[0].profile
    frame.attrs["results"] = str(where if isinstance(method, list) else where / specs[0].name)
    return frame


__all__ = ["evaluate", "run_spec", "results_of", "check_device", "writable_dir"]

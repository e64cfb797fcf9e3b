"""The runner: a ``RunSpec`` (a method on systems x splits) becomes one task per (method,
system), run in this process or shared out over a pool, by default one process per CPU
core (``default_workers``). Each task loads the method in a host of its own (a worker
process by default, see ``pidm_bench.isolation``) and runs its conditions
(``pidm_bench.execution.condition``: the trial loop, the scoring and the records).

The runner knows nothing of any one method: it talks to a host, and the host to the method
through ``pidm_bench.core.interface``. Systems are independent tasks and can be fanned out
through any concurrent.futures executor (local processes, or a Dask cluster's executor).
"""

from __future__ import annotations

import os
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import asdict, replace
from typing import Any

from tqdm.auto import tqdm

from pidm_bench.core.errors import BenchError
from pidm_bench.data.paths import CACHE_ENV, DATASETS_ENV
from pidm_bench.execution.condition import run_on_host
from pidm_bench.execution.spec import RunSpec
from pidm_bench.isolation.host import make_host
from pidm_bench.isolation.lifetime import die_with_parent
from pidm_bench.isolation.limits import WorkerLimits
from pidm_bench.isolation.session import LoadRequest
from pidm_bench.systems import get_system


def _adopt_paths(spec: RunSpec) -> None:
    """Make the spec's datasets and cache folders this process's (a task on a Dask worker
    must read the files the client meant, not whatever its environment names)."""
    for value, variable in ((spec.datasets_path, DATASETS_ENV), (spec.cache_path, CACHE_ENV)):
        if value is not None:
            os.environ[variable] = value


def run_system(spec: RunSpec, system: str, protocols: list[str] | None = None) -> dict[str, Any]:
    """Run ``spec`` on one system (every split), under ``spec.protocol`` or, given
    ``protocols``, under each of them in turn with one method host (a sweep: the method is
    loaded and fitted once). Returns counts by status (by protocol, given ``protocols``).
    Never raises for a method's failure (that is recorded per trial); a configuration the
    method rejects is a ConfigError."""
    _adopt_paths(spec)
    sys_ = get_system(system)
    request = LoadRequest(spec.method, spec.profile, system, spec.overrides, spec.device, spec.progress)
    limits = WorkerLimits(memory_mb=spec.memory_limit_mb)
    host = make_host(request, spec.isolation, [spec.results_dir], cls=spec.method_class, limits=limits)
    try:
        if protocols is None:
            return run_on_host(spec, sys_.name, host)
        return {p: run_on_host(replace(spec, protocol=p), sys_.name, host) for p in protocols}
    finally:
        host.close()


def _init_worker(threads: int) -> None:
    die_with_parent()  # a killed run takes its system processes (and their workers) with it
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))


def default_workers(tasks: int) -> int:
    """One process per CPU core, and no more than there are tasks to share out."""
    return max(1, min(os.cpu_count() or 1, tasks))


def run(
    spec: RunSpec,
    executor: Executor | None = None,
    workers: int | None = None,
    protocols: list[str] | None = None,
) -> dict[str, Any]:
    """Run every system of ``spec`` (under each of ``protocols``, if given: see
    ``run_system``): in this process when ``workers`` is 1 and no executor is given,
    otherwise one task per system on ``executor`` (default: local processes, ``workers``
    of them, by default ``default_workers``)."""
    return run_all([spec], executor, workers, protocols)[spec.name]


def run_all(
    specs: list[RunSpec],
    executor: Executor | None = None,
    workers: int | None = None,
    protocols: list[str] | None = None,
) -> dict[str, dict[str, Any]]:
    """Run several specs as one pool of (spec, system) tasks, in the order given, so no
    worker idles while another method still has systems to run (several methods, or the
    variants of an ablation, in one call). Returns the counts by spec name, then system.
    Tasks that share a trained model (variants of one network) wait on the model cache's
    lock, and the second loads what the first trained: list the variant that trains first.
    ``workers`` None is ``default_workers`` of the task count: on 2 cores the main job's
    five systems run two at a time, one thread each, which is the official run's setting
    (its records are reproduced bit for bit) and, since one sampler gains only 1.2x from
    a second thread, 1.6x the throughput of one process on both cores."""
    names = [spec.name for spec in specs]
    if len(set(names)) != len(names):
        raise BenchError(f"a method is named twice in {', '.join(names)}; name each once")
    if any(spec.method_class is not None for spec in specs):
        if (workers or 1) > 1 or executor is not None:
            raise BenchError("a method that runs in this process cannot fan out to workers; use workers=1")
        workers = 1
    if workers is None:
        workers = default_workers(sum(len(spec.systems) for spec in specs))
    if workers < 1:
        raise BenchError(f"workers={workers}: give at least 1")
    if executor is None and workers <= 1:
        return {spec.name: {s: run_system(spec, s, protocols) for s in spec.systems} for spec in specs}
    own = executor is None
    if own:
        threads = max(1, (os.cpu_count() or 1) // workers)
        executor = ProcessPoolExecutor(workers, initializer=_init_worker, initargs=(threads,))
    progress = any(spec.progress for spec in specs)
    quiet = [RunSpec(**{**asdict(spec), "progress": False}) for spec in specs]
    try:
        futures = {
            executor.submit(run_system, q, s, protocols): (q.name, s) for q in quiet for s in q.systems
        }
        done: dict[tuple[str, str], Any] = {}
        desc = f"{names[0]} systems" if len(specs) == 1 else f"{len(specs)} methods x systems"
        bar = tqdm(total=len(futures), desc=desc, disable=not progress, unit="system")
        for future in as_completed(futures):
            done[futures[future]] = future.result()
            bar.update()
        bar.close()
        return {spec.name: {s: done[spec.name, s] for s in spec.systems} for spec in specs}
    finally:
        if own:
            executor.shutdown()

"""What one run is asked to do (``RunSpec``): a method on systems x splits, with its
profile, overrides, isolation, limits and folders. Plain data, shared by the scheduler
(``runner``) and the trial loop (``condition``), which import it from here."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pidm_bench.core.interface import DEFAULT_PROFILE
from pidm_bench.core.kinds import PROCESS, Isolation
from pidm_bench.data.protocols import DEFAULT_PROTOCOL
from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.isolation.limits import DEFAULT_MEMORY_MB
from pidm_bench.store.results import DEFAULT_RESULTS
from pidm_bench.systems import SYSTEM_NAMES

DEFAULT_RETRIES = 1


@dataclass
class RunSpec:
    """One ``pidm-bench run``: a method on systems x splits, N trials each.

    ``overrides`` update the profile's configuration (e.g. ``{"lambda_base": 0.5}``);
    ``label`` names the results folder (default: the method's name), so variants of one
    method (an ablation) keep separate records. ``timeout_s`` bounds each reconstruct
    call, ``fit_timeout_s`` the fit, ``memory_limit_mb`` what a worker may allocate
    (:mod:`pidm_bench.isolation.limits`; None: unlimited); a failed trial is attempted up to ``retries`` more
    times (in this run and, while attempts remain, in reruns). ``isolation`` is
    'process' (a worker process per method and system), 'sandbox' (that worker under
    bubblewrap) or 'in-process' (trusted code only; ``method_class`` is then the class
    itself, for one that cannot be imported by name). ``save_reconstructions`` writes each
    scored trial's reconstruction as Parquet next to the records, ``save_samples`` its samples
    (a probabilistic method's; what the reference-posterior study scores); ``retrain`` fits anew,
    ignoring shipped checkpoints and cached models made before the spec was (``created_at``),
    so variants sharing one network train it once. ``datasets_path`` and ``cache_path``
    travel with the spec to whatever process runs it (a Dask worker has its own
    environment): set, they are the datasets and cache folders there.
    """

    method: str
    systems: list[str] = field(default_factory=lambda: list(SYSTEM_NAMES))
    splits: list[str] = field(default_factory=lambda: list(TEST_SPLITS))
    trials: int | None = None
    # the trials to run by index (verify's rerun of a sample); None: the first ``trials``
    trial_indices: list[int] | None = None
    profile: str = DEFAULT_PROFILE
    device: str = "cpu"
    results_dir: Path = DEFAULT_RESULTS
    protocol: str = DEFAULT_PROTOCOL
    overrides: dict[str, Any] = field(default_factory=dict)
    batch_size: int | None = None
    label: str | None = None
    progress: bool = True
    timeout_s: float | None = None
    fit_timeout_s: float | None = None
    memory_limit_mb: int | None = DEFAULT_MEMORY_MB
    retries: int = DEFAULT_RETRIES
    isolation: Isolation = PROCESS
    method_class: type | None = None
    save_reconstructions: bool = False
    save_samples: bool = False
    retrain: bool = False
    created_at: float = field(default_factory=time.time)
    datasets_path: str | None = None
    cache_path: str | None = None

    @property
    def name(self) -> str:
        return self.label or self.method

    @property
    def max_attempts(self) -> int:
        return 1 + max(0, self.retries)

    def trials_of(self, size: int) -> list[int]:
        """The trials this spec runs of a test set of ``size``: ``trial_indices`` (those in
        range, in order), else the first ``trials`` (all for None)."""
        if self.trial_indices is not None:
            return sorted({i for i in self.trial_indices if 0 <= i < size})
        return list(range(size if self.trials is None else min(self.trials, size)))

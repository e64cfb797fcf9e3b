"""Shared setup of the performance suite (pytest-benchmark; commands in benchmarks/README.md).

Everything runs on one thread (torch, OpenBLAS, OpenMP), so a timing is one core's and two
runs on a busy 2-core machine disturb each other less. The inputs are made here once per
session: synthetic trajectories (RK4 from the systems' initial boxes; no dataset, no cache),
the learned methods' smoke-sized models trained on them, and a small results folder that the
runner writes from the frozen test files at the smoke profile (``smoke_results``: the site
and the store start from it). Everything written, the cache included (``PIDM_BENCH_CACHE``),
goes to the session's temporary folder.

Slow benchmarks use ``benchmark.pedantic`` with rounds of their own (``pedantic`` below);
``--bench-rounds N`` sets every one of them to N rounds (``--bench-rounds=1`` with
``--benchmark-min-rounds=1 --benchmark-max-time=0.1``: a quick end-to-end check whose
timings mean nothing). Nothing here asserts on a time.
"""

# the thread settings must come before numpy and torch are imported
# ruff: noqa: E402

from __future__ import annotations

import os

# before numpy or torch is imported: their thread pools size themselves on first use
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from pidm_bench.core.interface import ObservationBatch, TrainingData
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, get_protocol
from pidm_bench.science.integrators import rk4_integrate
from pidm_bench.systems import System, get_system

L, DT = 1000, 0.05  # the benchmark's trajectories: 1000 samples 0.05 apart
N_TRAIN, N_VAL, N_TEST = 16, 8, 16  # synthetic trajectories per system, in that order
PEAK_N = 2048  # the peak's matmul: (2048 x 2048) @ (2048 x 2048) in float32, 17.2 GFLOP


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--bench-rounds",
        type=int,
        default=None,
        help="rounds of every slow (pedantic) benchmark; default: each benchmark's own",
    )


def pytest_benchmark_update_machine_info(config: pytest.Config, machine_info: dict[str, Any]) -> None:
    """Beside pytest-benchmark's own machine info (cpu, node, python, ...): what else sets a
    timing here. Only settled facts: a compare warns where the machine info differs."""
    import torch

    machine_info["pidm_bench"] = {
        "cpu_count": os.cpu_count(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "torch_threads": torch.get_num_threads(),
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "machine": platform.machine(),
    }


def pytest_benchmark_update_json(config: pytest.Config, benchmarks: list, output_json: dict) -> None:
    """The load of the machine when the run was saved (1, 5 and 15 minute averages), to
    judge how noisy its timings are; kept out of the machine info, which a compare matches."""
    output_json["load_average"] = list(os.getloadavg())


@pytest.fixture(scope="session", autouse=True)
def _own_cache(tmp_path_factory: pytest.TempPathFactory):
    """A fresh, empty cache for the session (``PIDM_BENCH_CACHE``, inherited by the workers):
    no benchmark reads what an earlier run or another checkout left there, or writes to it."""
    before = os.environ.get("PIDM_BENCH_CACHE")
    os.environ["PIDM_BENCH_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if before is None:
        os.environ.pop("PIDM_BENCH_CACHE", None)
    else:
        os.environ["PIDM_BENCH_CACHE"] = before


@pytest.fixture(scope="session", autouse=True)
def _one_thread():
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def pedantic(benchmark, request: pytest.FixtureRequest) -> Callable[..., Any]:
    """``pedantic(fn, rounds=3, setup=None, warmup_rounds=0)``: ``benchmark.pedantic`` for a
    slow call, its rounds overridden by ``--bench-rounds``."""
    override = request.config.getoption("--bench-rounds")

    def run(fn: Callable[..., Any], rounds: int = 3, setup=None, warmup_rounds: int = 0) -> Any:
        if override is not None:
            rounds, warmup_rounds = max(1, override), min(warmup_rounds, max(0, override - 1))
        return benchmark.pedantic(fn, setup=setup, rounds=rounds, warmup_rounds=warmup_rounds)

    return run


class Report:
    """What a benchmark adds to its ``extra_info`` (saved with the run) once it has run;
    with benchmarks disabled only the inputs are recorded, no rates."""

    def __init__(self, benchmark) -> None:
        self.benchmark = benchmark

    def seconds(self) -> tuple[float, float] | None:
        """(mean, min) seconds of one call; None when benchmarks are disabled."""
        stats = getattr(self.benchmark, "stats", None)
        if stats is None:
            return None
        return float(stats.stats.mean), float(stats.stats.min)

    def per(self, items: int, unit: str) -> None:
        """The call's mean and min seconds divided by the ``items`` (trials, records) it handles."""
        info = self.benchmark.extra_info
        info["trajectories" if unit == "trajectory" else unit + "s"] = items
        t = self.seconds()
        if t is not None:
            info[f"mean_s_per_{unit}"] = t[0] / items
            info[f"min_s_per_{unit}"] = t[1] / items

    def flops(self, flops: int, peak_gflops: float) -> None:
        """The call's FLOP count (torch's flop counter: matmuls, convolutions and attention,
        backward included; elementwise work is not counted) and the achieved GFLOP/s, mean
        and best round, beside one core's float32 peak measured in this session."""
        info = self.benchmark.extra_info
        info["flops"] = int(flops)
        info["peak_gflop_per_s_one_core"] = round(peak_gflops, 2)
        t = self.seconds()
        if t is not None:
            info["gflop_per_s_mean"] = round(flops / t[0] / 1e9, 3)
            info["gflop_per_s_best"] = round(flops / t[1] / 1e9, 3)
            info["share_of_peak_best"] = round(flops / t[1] / 1e9 / peak_gflops, 4)


@pytest.fixture
def report(benchmark) -> Report:
    return Report(benchmark)


# one core's peak


def _matmul_seconds(n: int, repeats: int) -> float:
    import torch

    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b  # first call: allocation and kernel choice
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - start)
    return best


@pytest.fixture(scope="session")
def peak_gflops() -> float:
    """One core's float32 peak in this session, GFLOP/s: the best of 10 large matmuls on one
    thread (what the U-Net's achieved rate is set beside)."""
    return 2 * PEAK_N**3 / _matmul_seconds(PEAK_N, 10) / 1e9


# synthetic problems


@dataclass
class Problem:
    """Trajectories (N, L, D) of one system at its training-range midpoint, normalised on
    the training part; ``train`` / ``val`` / ``test`` are index ranges into them."""

    system: System
    states: np.ndarray
    params: np.ndarray
    normalisation: Normalisation

    train = slice(0, N_TRAIN)
    val = slice(N_TRAIN, N_TRAIN + N_VAL)
    test = slice(N_TRAIN + N_VAL, N_TRAIN + N_VAL + N_TEST)

    def batch(self, n: int, oracle: bool = False) -> ObservationBatch:
        """The first ``n`` test trajectories observed under the benchmark's default protocol
        (each with its own seed); true parameters only for an ``oracle`` method."""
        protocol = get_protocol(DEFAULT_PROTOCOL)
        states = self.states[self.test][:n]
        drawn = [protocol.observe(x, self.normalisation, 1000 + i) for i, x in enumerate(states)]
        return ObservationBatch(
            system=self.system,
            times=np.arange(L) * DT,
            mask=np.stack([d[0] for d in drawn]),
            y=np.stack([d[2] for d in drawn]),
            y_norm=np.stack([d[1] for d in drawn]),
            noise_std=protocol.physical_noise_std(self.normalisation),
            noise_std_norm=protocol.noise_std,
            normalisation=self.normalisation,
            seeds=np.arange(len(states)) + 1000,
            true_params=self.params[self.test][:n] if oracle else None,
        )

    def training_data(self) -> TrainingData:
        """A method's ``fit`` handle over the synthetic train and val trajectories."""
        parts = {"train": self.train, "val": self.val}

        def load(split: str, n: int | None) -> _Split:
            s = parts[split]
            return _Split(self.states[s][:n], self.params[s][:n])

        return TrainingData(system=self.system, normalisation=self.normalisation, loader=load)


class _Split:
    """What ``TrainingData.load`` hands a method: states, params and a data hash."""

    def __init__(self, states: np.ndarray, params: np.ndarray) -> None:
        self.states, self.params, self.data_hash = states, params, "synthetic"

    def __len__(self) -> int:
        return len(self.states)


def synthetic_trajectories(system: System, n: int, seed: int, spinup: int = 200, substeps: int = 5):
    """``n`` trajectories of L samples at the training-range midpoint from the initial box,
    after ``spinup`` samples (as the datasets drop their transient), by RK4 in ``substeps``
    sub-steps; starts that leave the amplitude bound are dropped, as the generator drops them."""
    rng = np.random.default_rng(seed)
    box = np.asarray(system.initial_box, dtype=float)
    starts = 2 * n
    x = rng.uniform(box[:, 0], box[:, 1], size=(starts, system.state_dim))
    params = np.tile(system.midpoint_params(), (starts, 1))
    out = np.empty((starts, spinup + L, system.state_dim))
    with np.errstate(all="ignore"):
        for k in range(spinup + L):
            out[:, k] = x
            x = rk4_integrate(system.vector_field, x, params, DT, substeps)
    kept = np.flatnonzero(np.all(np.abs(out) < system.amplitude_bound, axis=(1, 2)))[:n]
    if len(kept) < n:
        raise RuntimeError(f"{system.name}: only {len(kept)} of {starts} synthetic starts stayed bounded")
    return out[kept, spinup:], params[kept]


@pytest.fixture(scope="session")
def problem() -> Callable[[str], Problem]:
    """``problem(system_name)``: that system's synthetic problem, made once per session."""
    made: dict[str, Problem] = {}

    def get(name: str) -> Problem:
        if name not in made:
            system = get_system(name)
            states, params = synthetic_trajectories(system, N_TRAIN + N_VAL + N_TEST, seed=1)
            norm = Normalisation.fit(states[Problem.train], params[Problem.train])
            made[name] = Problem(system, states, params, norm)
        return made[name]

    return get


# the smoke results folder: records and reconstructions of fast methods, made by the runner


SITE_SYSTEMS = ["lorenz63", "rossler"]
SITE_METHODS = ["linear-interp", "cubic-spline"]


@pytest.fixture(scope="session")
def smoke_results(tmp_path_factory: pytest.TempPathFactory):
    """A results folder as the runner writes it: the untrained methods at the smoke profile
    on two systems, 4 trials per split, linear-interp's reconstructions saved (the site draws
    them). Returns (results folder, profile)."""
    import pidm_bench

    results = tmp_path_factory.mktemp("smoke-results")
    for method in SITE_METHODS:
        pidm_bench.evaluate(
            method,
            systems=SITE_SYSTEMS,
            trials=4,
            profile="smoke",
            results_dir=results,
            progress=False,
            save_reconstructions=method == "linear-interp",
        )
    return results, "smoke"

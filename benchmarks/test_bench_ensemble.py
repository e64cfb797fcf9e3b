"""The ensemble baselines' reconstruction per trajectory: EnKF (the oracle filter) and EnKS
(the RTS smoother) at the ``cpu`` profile (50 members, each system's RK4 sub-steps) on a
batch of trials assimilated together, as the runner batches them, per system. Their
published twin-experiment scores and the sub-step sweep are ``benchmarks/bench_enkf.py``."""

from __future__ import annotations

import pytest

from pidm_bench.methods.enkf import EnKF, EnKS
from pidm_bench.methods.ensemble import Climatology
from pidm_bench.systems import SYSTEM_NAMES

TRIALS = 10  # one batch (the cpu profile batches 30; the work is vectorised over them)


@pytest.mark.benchmark(group="ensemble")
@pytest.mark.parametrize("method", [EnKF, EnKS], ids=lambda c: c.name)
@pytest.mark.parametrize("system_name", SYSTEM_NAMES)
def test_ensemble_reconstruct(pedantic, report, problem, system_name: str, method) -> None:
    p = problem(system_name)
    config = method.default_config("cpu", p.system)
    m = method(p.system, config)
    m.progress = False
    m.climatology = Climatology.from_trajectories(p.states[p.train], config["climatology_stride"])
    batch = p.batch(TRIALS, oracle=method.capabilities.oracle)
    out = pedantic(lambda: m.reconstruct(batch), rounds=3)
    assert out.states.shape == (TRIALS, *p.states.shape[1:])
    report.benchmark.extra_info.update(members=config["members"], substeps=config["substeps"])
    report.per(TRIALS, "trajectory")

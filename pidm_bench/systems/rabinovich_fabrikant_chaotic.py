"""Rabinovich-Fabrikant at (alpha, gamma) = (1.1, 0.87), where it is chaotic (Danca and
Chen 2004): the premise-true twin of the paper's limit-cycle instance, with the same
vector field (:mod:`pidm_bench.systems.rabinovich_fabrikant`) and its own ranges."""

from __future__ import annotations

from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System
from pidm_bench.systems.rabinovich_fabrikant import vector_field

SYSTEM = System(
    name="rabinovich_fabrikant_chaotic",
    title="Rabinovich-Fabrikant, chaotic (3D)",
    state_names=("x", "y", "z"),
    param_names=("alpha", "gamma"),
    vector_field=vector_field,
    # Checked by the spectrum (300 time units from a point of the canonical attractor) on a
    # 3 x 3 grid of each box: all 9 ID and 6 OOD points chaotic. Chaos lives on a narrow band
    # about alpha - gamma in [0.22, 0.28] (below it orbits escape, above it they settle on
    # cycles: a 5 x 5 grid over alpha 1.0-1.2, gamma 0.83-0.91), hence small boxes along it.
    param_ranges={
        "id": ((1.10, 1.12), (0.85, 0.87)),
        "ood": ((1.14, 1.15), (0.88, 0.90)),
    },
    initial_box=((-2.0, 2.0), (-2.0, 2.0), (0.0, 2.0)),
    # the limit-cycle instance's solver: the same data path for both Rabinovich-Fabrikants
    solver=SolverSettings("LSODA", 1e-5, 1e-7, 0.02),
    amplitude_bound=10.0,
    lyapunov=LyapunovSettings(m=3, tau=5, min_tsep=100, tlen=100),
    lambda_base=0.5,
    canonical_params=(1.1, 0.87),
    partial_channels=(0,),
    reference_mle=0.198,
    premise_regimes=("chaotic",),
    notes={
        "divergence": "the divergence of the vector field is the constant 2 (gamma - alpha)",
        "premise": "chaotic (one positive exponent) on every test trajectory",
    },
)

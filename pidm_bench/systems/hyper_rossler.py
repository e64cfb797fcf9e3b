"""The hyperchaotic Rossler system (Rossler 1979), the premise-true hyperchaotic benchmark:
dx = -(y + z), dy = x + a y + w, dz = b + x z, dw = -c z + d w; two positive exponents at
(a, b, c, d) = (0.25, 3, 0.5, 0.05) (Wolf, Swift, Swinney and Vastano 1985)."""

from __future__ import annotations

from typing import Any

from pidm_bench.core.arrays import stack_last
from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System


def vector_field(x: Any, p: Any) -> Any:
    """Hyperchaotic Rossler vector field; ``p = (a, b, c, d)``."""
    a, b, c, d = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    u, v, w, q = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    return stack_last([-(v + w), u + a * v + q, b + u * w, -c * w + d * q])


SYSTEM = System(
    name="hyper_rossler",
    title="Hyperchaotic Rössler (4D)",
    state_names=("x", "y", "z", "w"),
    param_names=("a", "b", "c", "d"),
    vector_field=vector_field,
    # Checked by the spectrum (1000 time units from a point of the canonical attractor) at
    # every corner of each box: ID 15 of 16 corners hyperchaotic (one left the bound), OOD
    # 6 of 8 corners with a <= 0.245 hyperchaotic. Two positive exponents hold over a wide b
    # (2.5 to 4) but the attractor is lost (orbits escape) for a outside about [0.23, 0.26], c
    # outside [0.45, 0.55] or d off 0.05 by 0.005, hence narrow a, c, d and an OOD split that
    # moves b (and c) out of the ID box.
    param_ranges={
        "id": ((0.245, 0.255), (2.9, 3.1), (0.49, 0.51), (0.049, 0.051)),
        "ood": ((0.245, 0.255), (3.3, 3.9), (0.47, 0.49), (0.049, 0.051)),
    },
    initial_box=((-20.0, 0.0), (-15.0, 5.0), (0.0, 1.0), (10.0, 30.0)),
    solver=SolverSettings("DOP853", 1e-7, 1e-9, 0.1),
    amplitude_bound=1000.0,
    lyapunov=LyapunovSettings(m=4, tau=5, min_tsep=300, tlen=300),
    lambda_base=2.0,
    canonical_params=(0.25, 3.0, 0.5, 0.05),
    partial_channels=(0, 1),
    reference_mle=0.11,
    premise_regimes=("hyperchaotic",),
    notes={"premise": "hyperchaotic (two positive exponents) on every test trajectory"},
)

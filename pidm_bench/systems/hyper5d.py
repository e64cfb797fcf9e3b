"""A 5-D hyperchaotic extension of Lorenz (paper eq. hyper5d)."""

from __future__ import annotations

from typing import Any

from pidm_bench.core.arrays import stack_last
from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System


def vector_field(x: Any, p: Any) -> Any:
    """Hyper5D vector field; ``p = (p1, p2, p3)``."""
    p1, p2, p3 = p[..., 0], p[..., 1], p[..., 2]
    x1, x2, x3, x4, x5 = (x[..., i] for i in range(5))
    return stack_last(
        [
            p1 * (x2 - x1) + x4,
            p2 * x1 - x2 - x1 * x3 + x5,
            x1 * x2 - p3 * x3,
            -x1 * x3 + 0.1 * x4,
            -x2 * x3 + 0.1 * x5,
        ]
    )


SYSTEM = System(
    name="hyper5d",
    title="Hyper5D (5D)",
    state_names=("x1", "x2", "x3", "x4", "x5"),
    param_names=("p1", "p2", "p3"),
    vector_field=vector_field,
    param_ranges={
        "id": ((8.0, 12.0), (20.0, 35.0), (2.0, 4.0)),
        # Not in the paper's text; its code uses the Lorenz63 OOD ranges.
        "ood": ((5.0, 8.0), (15.0, 20.0), (1.5, 2.0)),
    },
    initial_box=tuple((-5.0, 5.0) for _ in range(5)),
    solver=SolverSettings("DOP853", 1e-7, 1e-9, 0.1),
    amplitude_bound=500.0,
    lyapunov=LyapunovSettings(m=5, tau=2, min_tsep=25, tlen=75),
    lambda_base=1.5,
    canonical_params=(10.0, 28.0, 8.0 / 3.0),
    partial_channels=(0, 1),  # the partial-observation protocol sees x1 and x2
    notes={"ood": "OOD ranges from the paper's code (the Lorenz63 OOD ranges)"},
)

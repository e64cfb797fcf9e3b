"""Rossler (1976): dx = -y - z, dy = x + a y, dz = b + z (x - c)."""

from __future__ import annotations

from typing import Any

from pidm_bench.core.arrays import stack_last
from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System


def vector_field(x: Any, p: Any) -> Any:
    """Rossler vector field; ``p = (a, b, c)``."""
    a, b, c = p[..., 0], p[..., 1], p[..., 2]
    u, v, w = x[..., 0], x[..., 1], x[..., 2]
    return stack_last([-v - w, u + a * v, b + w * (u - c)])


SYSTEM = System(
    name="rossler",
    title="Rössler (3D)",
    state_names=("x", "y", "z"),
    param_names=("a", "b", "c"),
    vector_field=vector_field,
    param_ranges={
        "id": ((0.15, 0.25), (0.15, 0.25), (5.0, 7.0)),
        "ood": ((0.10, 0.15), (0.10, 0.15), (3.5, 5.0)),
    },
    initial_box=((-10.0, 10.0), (-10.0, 10.0), (0.0, 10.0)),
    solver=SolverSettings("DOP853", 1e-8, 1e-10, 0.1),
    amplitude_bound=200.0,
    lyapunov=LyapunovSettings(m=3, tau=1, min_tsep=300, tlen=300),
    lambda_base=2.0,
    canonical_params=(0.2, 0.2, 5.7),
    partial_channels=(0, 1),  # the partial-observation protocol sees x and y
    reference_mle=0.071,
)

"""Rabinovich-Fabrikant (1979), the stiff benchmark:
dx = y (z - 1 + x^2) + gamma x, dy = x (3 z + 1 - x^2) + gamma y, dz = -2 z (alpha + x y)."""

from __future__ import annotations

from typing import Any

from pidm_bench.core.arrays import stack_last
from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System


def vector_field(x: Any, p: Any) -> Any:
    """Rabinovich-Fabrikant vector field; ``p = (alpha, gamma)``."""
    alpha, gamma = p[..., 0], p[..., 1]
    u, v, w = x[..., 0], x[..., 1], x[..., 2]
    return stack_last(
        [
            v * (w - 1.0 + u * u) + gamma * u,
            u * (3.0 * w + 1.0 - u * u) + gamma * v,
            -2.0 * w * (alpha + u * v),
        ]
    )


SYSTEM = System(
    name="rabinovich_fabrikant",
    title="Rabinovich-Fabrikant (3D)",
    state_names=("x", "y", "z"),
    param_names=("alpha", "gamma"),
    vector_field=vector_field,
    param_ranges={
        "id": ((0.10, 0.18), (0.07, 0.13)),
        "ood": ((0.20, 0.30), (0.05, 0.09)),
    },
    initial_box=((-2.0, 2.0), (-2.0, 2.0), (0.0, 2.0)),
    solver=SolverSettings("LSODA", 1e-5, 1e-7, 0.02),
    amplitude_bound=10.0,
    lyapunov=LyapunovSettings(m=3, tau=5, min_tsep=100, tlen=100),
    lambda_base=0.5,
    canonical_params=(0.14, 0.10),
    partial_channels=(0,),  # the partial-observation protocol sees x only
    notes={"divergence": "the divergence of the vector field is the constant 2 (gamma - alpha)"},
)

"""Lorenz (1963): dx = sigma (y - x), dy = x (rho - z) - y, dz = x y - beta z."""

from __future__ import annotations

from typing import Any

from pidm_bench.core.arrays import stack_last
from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System


def vector_field(x: Any, p: Any) -> Any:
    """Lorenz-63 vector field; ``p = (sigma, rho, beta)``."""
    sigma, rho, beta = p[..., 0], p[..., 1], p[..., 2]
    u, v, w = x[..., 0], x[..., 1], x[..., 2]
    return stack_last([sigma * (v - u), u * (rho - w) - v, u * v - beta * w])


SYSTEM = System(
    name="lorenz63",
    title="Lorenz (3D)",
    state_names=("x", "y", "z"),
    param_names=("sigma", "rho", "beta"),
    vector_field=vector_field,
    param_ranges={
        "id": ((8.0, 12.0), (20.0, 35.0), (2.0, 4.0)),
        "ood": ((5.0, 8.0), (15.0, 20.0), (1.5, 2.0)),
    },
    initial_box=((-15.0, 15.0), (-15.0, 15.0), (10.0, 35.0)),
    solver=SolverSettings("DOP853", 1e-8, 1e-10, 0.1),
    amplitude_bound=500.0,
    lyapunov=LyapunovSettings(m=3, tau=2, min_tsep=25, tlen=75),
    lambda_base=2.0,
    canonical_params=(10.0, 28.0, 8.0 / 3.0),
    partial_channels=(0,),  # the partial-observation protocol sees x only
    reference_mle=0.906,
    notes={"ood": "below the chaos threshold rho ~ 24.74 by design: many OOD orbits settle"},
)

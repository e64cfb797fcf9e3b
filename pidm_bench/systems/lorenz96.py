"""Lorenz (1996) ring with 20 variables: dx_j = (x_{j+1} - x_{j-2}) x_{j-1} - x_j + F."""

from __future__ import annotations

from typing import Any

from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System

N_VARIABLES = 20
# Periodic neighbours as index lists, which numpy and torch both accept.
_PLUS1 = [(j + 1) % N_VARIABLES for j in range(N_VARIABLES)]
_MINUS1 = [(j - 1) % N_VARIABLES for j in range(N_VARIABLES)]
_MINUS2 = [(j - 2) % N_VARIABLES for j in range(N_VARIABLES)]


def vector_field(x: Any, p: Any) -> Any:
    """Lorenz-96 vector field; ``p = (F,)``."""
    forcing = p[..., 0:1]
    return (x[..., _PLUS1] - x[..., _MINUS2]) * x[..., _MINUS1] - x + forcing


SYSTEM = System(
    name="lorenz96",
    title="Lorenz-96 (20D)",
    state_names=tuple(f"x{j + 1:02d}" for j in range(N_VARIABLES)),
    param_names=("F",),
    vector_field=vector_field,
    param_ranges={"id": ((7.0, 9.0),), "ood": ((9.0, 11.0),)},
    initial_box=tuple((-3.0, 3.0) for _ in range(N_VARIABLES)),
    solver=SolverSettings("RK45", 1e-6, 1e-8, 0.05),
    amplitude_bound=200.0,
    lyapunov=LyapunovSettings(m=3, tau=2, min_tsep=25, tlen=75),
    lambda_base=0.1,
    canonical_params=(8.0,),
    partial_channels=tuple(
        range(0, 20, 2)
    ),  # the partial-observation protocol sees every other variable: x01, x03, ..., x19
)

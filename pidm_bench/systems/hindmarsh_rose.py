"""Hindmarsh-Rose (1984) in chaotic bursting, the premise-true stiff benchmark: a slow-fast
neuron model, dx = y - a x^3 + b x^2 - z + I, dy = c - d x^2 - y, dz = r (s (x - x_R) - z),
with a = 1, b = 3, c = 1, d = 5, s = 4, x_R = -1.6 fixed and (r, I) the parameters.

Time is counted in units of :data:`TIME_UNIT` Hindmarsh-Rose time units (the vector field
is multiplied by it). The suite samples every system at dt = 0.05 for 1000 steps, and the
methods assume that grid (the EnKF's sub-steps, GRU-ODE's Euler step, the Lyapunov
estimator's lags); in the model's own time that window, 50 units, would hold two or three
spikes and a third of one slow period 1/r ~ 170. In units of 5 it spans 250 model time
units (about 11 spikes and 1.5 slow periods) at 0.25 per sample, about 40 samples per
inter-spike interval. Rates (Lyapunov exponents, Jacobian eigenvalues) are 5 times those
of the model's own time; their ratios (the stiffness ratio) are unchanged.
"""

from __future__ import annotations

from typing import Any

from pidm_bench.core.arrays import stack_last
from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System

TIME_UNIT = 5.0
# the fixed constants of the chaotic-bursting literature (Hindmarsh and Rose 1984)
A, B, C, D, S, X_REST = 1.0, 3.0, 1.0, 5.0, 4.0, -1.6


def vector_field(x: Any, p: Any) -> Any:
    """Hindmarsh-Rose vector field in time units of :data:`TIME_UNIT`; ``p = (r, I)``."""
    r, current = p[..., 0], p[..., 1]
    u, v, w = x[..., 0], x[..., 1], x[..., 2]
    return stack_last(
        [
            TIME_UNIT * (v - A * u**3 + B * u**2 - w + current),
            TIME_UNIT * (C - D * u**2 - v),
            TIME_UNIT * r * (S * (u - X_REST) - w),
        ]
    )


SYSTEM = System(
    name="hindmarsh_rose",
    title="Hindmarsh-Rose, chaotic bursting (3D)",
    state_names=("x", "y", "z"),
    param_names=("r", "I"),
    vector_field=vector_field,
    # Checked by the spectrum (1000 time units from a point of the canonical attractor) on a
    # 3 x 3 grid of each box: ID 8 of 9 chaotic, OOD 5 of 6 (r 0.0035-0.0045, I 3.34-3.37).
    # Periodic windows are dense in (r, I) (a box at r 0.0055-0.0065, I 3.22-3.30 around the
    # canonical point had 3 of 9 periodic); chaos is steadiest at I about 3.27-3.37. The OOD
    # split bursts more slowly (smaller r) under a larger current I.
    param_ranges={
        "id": ((0.0045, 0.0055), (3.27, 3.33)),
        "ood": ((0.0038, 0.0045), (3.33, 3.37)),
    },
    initial_box=((-1.5, 1.5), (-8.0, 0.0), (2.9, 3.4)),
    # implicit where stiff (LSODA switches to BDF on the slow stretches); a step of at most one
    # sample spacing (0.25 model time units) resolves each spike (about 1 model time unit wide)
    solver=SolverSettings("LSODA", 1e-7, 1e-9, 0.05),
    amplitude_bound=50.0,
    lyapunov=LyapunovSettings(m=3, tau=5, min_tsep=100, tlen=100),
    lambda_base=0.5,
    canonical_params=(0.006, 3.25),
    partial_channels=(0,),  # the membrane potential x, what an electrode records
    premise_regimes=("chaotic",),
    notes={"time": f"time in units of {TIME_UNIT:g} Hindmarsh-Rose time units"},
)

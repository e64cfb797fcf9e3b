"""The DP5 one-step residual of a trajectory: how far each state is from one Dormand-Prince
step of its predecessor. PIDM-DP's physics guidance (its mean square) and 4D-Var's
model-error term (the per-step vectors) read this one definition, so the two methods
penalise exactly the same departure from the dynamics."""

from __future__ import annotations

from typing import Any

from pidm_bench.science.integrators import dp5_step
from pidm_bench.systems import System


def one_step_residual(states: Any, params: Any, system: System, dt: float) -> Any:
    """``DP5(states[:, k]) - states[:, k+1]`` for every k: (B, L-1, D_s), one batched step.

    ``states`` (B, L, D_s) and ``params`` (B, P), physical units, torch (differentiable) or
    numpy."""
    return dp5_step(system.vector_field, states[:, :-1], params[:, None, :], dt) - states[:, 1:]


def physics_residual(states: Any, params: Any, system: System, dt: float) -> Any:
    """Per-trial MSE (B,) of ``one_step_residual``: PIDM-DP's physics residual."""
    return (one_step_residual(states, params, system, dt) ** 2).mean(axis=(1, 2))

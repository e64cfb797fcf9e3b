"""Explicit Runge-Kutta steps that serve numpy arrays and torch tensors.

``dp5_step`` is one step of the Dormand-Prince 5(4) pair (paper Appendix A), using its
5th-order weights; ``rk4_step`` is the classical 4th-order method. Both take states of
shape ``(..., D)`` and parameters broadcastable against them, so one call advances every
trajectory and every time index of a batch. With torch tensors they are differentiable
(float32 or float64); the tableau is kept in exact rational form and converted once.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction as Fr
from typing import Any

from pidm_bench.systems.base import VectorField


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta tableau: stage nodes ``c``, coupling rows ``a`` (row i has i
    entries), and the solution weights ``b``."""

    name: str
    c: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    order: int

    @classmethod
    def from_fractions(cls, name: str, c, a, b, order: int) -> ButcherTableau:
        return cls(
            name,
            tuple(float(v) for v in c),
            tuple(tuple(float(v) for v in row) for row in a),
            tuple(float(v) for v in b),
            order,
        )


DORMAND_PRINCE_5 = ButcherTableau.from_fractions(
    "dp5",
    c=(0, Fr(1, 5), Fr(3, 10), Fr(4, 5), Fr(8, 9), 1),
    a=(
        (),
        (Fr(1, 5),),
        (Fr(3, 40), Fr(9, 40)),
        (Fr(44, 45), Fr(-56, 15), Fr(32, 9)),
        (Fr(19372, 6561), Fr(-25360, 2187), Fr(64448, 6561), Fr(-212, 729)),
        (Fr(9017, 3168), Fr(-355, 33), Fr(46732, 5247), Fr(49, 176), Fr(-5103, 18656)),
    ),
    b=(Fr(35, 384), 0, Fr(500, 1113), Fr(125, 192), Fr(-2187, 6784), Fr(11, 84)),
    order=5,
)

CLASSICAL_RK4 = ButcherTableau.from_fractions(
    "rk4",
    c=(0, Fr(1, 2), Fr(1, 2), 1),
    a=((), (Fr(1, 2),), (0, Fr(1, 2)), (0, 0, 1)),
    b=(Fr(1, 6), Fr(1, 3), Fr(1, 3), Fr(1, 6)),
    order=4,
)


def rk_step(tableau: ButcherTableau, f: VectorField, x: Any, p: Any, h: Any) -> Any:
    """One explicit Runge-Kutta step of size ``h`` for the autonomous ODE dx/dt = f(x, p).

    ``h`` may be a float or an array broadcastable against ``x`` (per-trajectory steps).
    Zero coefficients are skipped, so no work is spent on them.
    """
    stages: list[Any] = []
    for row in tableau.a:
        increment = None
        for coefficient, k in zip(row, stages, strict=False):
            if coefficient != 0.0:
                term = coefficient * k
                increment = term if increment is None else increment + term
        stages.append(f(x if increment is None else x + h * increment, p))
    total = None
    for weight, k in zip(tableau.b, stages, strict=True):
        if weight != 0.0:
            term = weight * k
            total = term if total is None else total + term
    return x + h * total


def dp5_step(f: VectorField, x: Any, p: Any, h: Any) -> Any:
    """One Dormand-Prince 5th-order step (the ``b`` row of paper Appendix A)."""
    return rk_step(DORMAND_PRINCE_5, f, x, p, h)


def rk4_step(f: VectorField, x: Any, p: Any, h: Any) -> Any:
    """One classical RK4 step."""
    return rk_step(CLASSICAL_RK4, f, x, p, h)


def rk4_integrate(f: VectorField, x: Any, p: Any, h: float, substeps: int = 1) -> Any:
    """Advance by ``h`` in ``substeps`` equal RK4 steps (sub-stepping for stiff systems)."""
    dt = h / substeps
    for _ in range(substeps):
        x = rk4_step(f, x, p, dt)
    return x

"""DP5 and RK4 steps against scipy's explicit RK step (its own Dormand-Prince tableau), per
system, and the observed order of the local error when h halves.

    python benchmarks/integrator_accuracy.py
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import RK45, solve_ivp
from scipy.integrate._ivp.rk import rk_step
from tabulate import tabulate

from pidm_bench.science.integrators import dp5_step, rk4_step
from pidm_bench.systems import SYSTEMS

RK4_A = np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]], float)
RK4_B = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])
RK4_C = np.array([0, 0.5, 0.5, 1.0])


def attractor_points(system, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(system.canonical_params)
    box = np.asarray(system.initial_box)
    x0 = np.random.default_rng(0).uniform(box[:, 0], box[:, 1])
    sol = solve_ivp(
        lambda _, x: system.vector_field(x, p),
        (0, 20),
        x0,
        t_eval=np.linspace(5, 20, n),
        method="LSODA",
        rtol=1e-8,
        atol=1e-10,
    )
    return sol.y.T, p


def reference_step(system, x, p, h, a, b, c) -> np.ndarray:
    f = lambda _t, y: system.vector_field(y, p)  # noqa: E731
    return rk_step(f, 0.0, x, f(0.0, x), h, a, b, c, np.empty((len(b) + 1, len(x))))[0]


def observed_order(step, system, x, p, h0: float = 0.02) -> float:
    f = lambda _t, y: system.vector_field(y, p)  # noqa: E731
    errs = []
    for h in (h0, h0 / 2):
        exact = solve_ivp(f, (0, h), x, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
        errs.append(np.linalg.norm(step(system, x, p, h) - exact))
    return float(np.log2(errs[0] / errs[1])) - 1.0  # local error ~ h^(order+1)


def main() -> None:
    rows = []
    for name, system in SYSTEMS.items():
        points, p = attractor_points(system)
        dp5 = max(
            np.max(
                np.abs(
                    dp5_step(system, x, p, 0.05) - reference_step(system, x, p, 0.05, RK45.A, RK45.B, RK45.C)
                )
            )
            for x in points
        )
        rk4 = max(
            np.max(
                np.abs(rk4_step(system, x, p, 0.05) - reference_step(system, x, p, 0.05, RK4_A, RK4_B, RK4_C))
            )
            for x in points
        )
        rows.append(
            [
                name,
                f"{dp5:.2e}",
                f"{rk4:.2e}",
                f"{observed_order(dp5_step, system, points[0], p):.2f}",
                f"{observed_order(rk4_step, system, points[0], p):.2f}",
            ]
        )
    print(
        tabulate(
            rows,
            headers=[
                "system",
                "DP5 max abs diff vs scipy",
                "RK4 max abs diff vs scipy",
                "DP5 observed order",
                "RK4 observed order",
            ],
            tablefmt="github",
        )
    )


if __name__ == "__main__":
    main()

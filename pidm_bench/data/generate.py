"""Ground-truth trajectories: solve_ivp per system as in the paper, exact sample spacing,
transient dropped, blow-ups redrawn and counted, a regime label from each trajectory's data.

Every trajectory has its own random stream, ``SeedSequence(seed, spawn_key=(index,))``,
so any subset of a split can be regenerated on its own, in any order, on any number of
processes, and comes out bit-identical (for the same numpy and scipy).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from pidm_bench.systems.base import System

DT = 0.05
TRANSIENT_STEPS = 700
KEPT_STEPS = 1000
MAX_ATTEMPTS = 200
REGIMES = ("chaotic", "periodic", "fixed_point")


@dataclass(frozen=True)
class GeneratorSettings:
    """What defines a generated trajectory besides its system and seed."""

    dt: float = DT
    transient_steps: int = TRANSIENT_STEPS
    kept_steps: int = KEPT_STEPS

    @property
    def kept_times(self) -> np.ndarray:
        """Sample times of the kept window: exactly ``dt * k`` (not the paper code's
        ``linspace`` spacing of 0.0500294)."""
        n = self.transient_steps + self.kept_steps
        return (np.arange(n) * self.dt)[self.transient_steps :]


@dataclass
class Trajectory:
    """One accepted trajectory with the bookkeeping of how it was obtained."""

    states: np.ndarray  # (L, D) physical units
    params: np.ndarray  # (P,)
    initial_state: np.ndarray  # (D,) at t = 0, before the transient
    tail_regime: str  # classify_regime's label; the spectrum's is the regimes table's
    redraws: Counter = field(default_factory=Counter)


def trajectory_rng(seed: int, index: int) -> np.random.Generator:
    """The random stream of trajectory ``index`` of the split seeded ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def simulate(
    system: System, x0: np.ndarray, params: np.ndarray, settings: GeneratorSettings
) -> tuple[np.ndarray | None, str]:
    """Integrate from ``x0`` and return the kept window, or ``None`` and the reason it
    was rejected (solver failure, non-finite values, amplitude bound exceeded)."""
    n = settings.transient_steps + settings.kept_steps
    t_eval = np.arange(n) * settings.dt
    p = np.asarray(params, dtype=float)
    solver = system.solver
    t_kept = settings.transient_steps * settings.dt
    bound = system.amplitude_bound

    def out_of_bounds(t: float, x: np.ndarray) -> float:
        # Ends a doomed integration early instead of letting the solver grind through a
        # blow-up (stiff as |x| grows): past the transient at the paper's bound (the same
        # rejection, only sooner), during it at five times the bound, which no orbit of
        # these systems that returns within the bound reaches.
        return (bound if t >= t_kept else 5.0 * bound) - float(np.max(np.abs(x)))

    out_of_bounds.terminal = True
    # imported here: every process that only reads frozen data (each method's worker,
    # every run) would otherwise pay about 1 s of scipy.integrate and scipy.signal imports
    from scipy.integrate import solve_ivp

    try:
        with np.errstate(all="ignore"):
            sol = solve_ivp(
                lambda _t, x: system.vector_field(x, p),
                (0.0, float(t_eval[-1])),
                np.asarray(x0, dtype=float),
                method=solver.method,
                t_eval=t_eval,
                rtol=solver.rtol,
                atol=solver.atol,
                max_step=solver.max_step,
                events=out_of_bounds,
            )
    except (ValueError, ArithmeticError) as exc:  # a solver that breaks on overflow
        return None, f"solver_error:{type(exc).__name__}"
    if sol.status == 1:
        return None, "amplitude_bound" if sol.t[-1] >= t_kept else "escaped"
    if not sol.success or sol.y.shape[1] != n:
        return None, "solver_failure"
    kept = sol.y.T[settings.transient_steps :]
    if not np.all(np.isfinite(kept)):
        return None, "non_finite"
    if np.max(np.abs(kept)) >= system.amplitude_bound:
        return None, "amplitude_bound"
    return kept, ""


def classify_regime(states: np.ndarray, tail: int = 300) -> str:
    """The tail heuristic: label a trajectory chaotic, periodic or fixed_point from its own
    samples (the frozen files' ``regime`` column, read as ``tail_regime``; the benchmark's one
    regime label is the Lyapunov spectrum's, :func:`pidm_bench.data.regimes.regime_of`).

    * ``fixed_point``: over the last ``tail`` steps every channel's standard deviation is
      below 1% of the trajectory's scale (the larger of 1 and the largest |mean| there):
      the orbit has settled (the paper's code used an absolute 0.5 on Lorenz).
    * ``periodic``: the local maxima of the highest-variance channel, located to
      sub-sample accuracy by parabolic interpolation, take few distinct values: chaining
      the sorted maxima at a tolerance of 0.1% of the channel's range gives at most 8
      groups and at most half as many groups as maxima (each value recurs). A period-k
      orbit repeats k maxima while chaotic maxima spread over an interval. Slow drifts
      and quasi-periodic orbits with very narrow spreads of maxima land here too, and so
      do orbits with fewer than 4 maxima in the window (slow decays).
    * ``chaotic``: everything else.
    """
    last = states[-tail:]
    scale = max(1.0, float(np.max(np.abs(last.mean(axis=0)))))
    if float(np.max(last.std(axis=0))) < 0.01 * scale:
        return "fixed_point"
    from scipy.signal import find_peaks  # imported here: see solve_ivp above

    channel = states[:, int(np.argmax(states.var(axis=0)))]
    peaks, _ = find_peaks(channel)
    peaks = peaks[(peaks > 0) & (peaks < len(channel) - 1)]
    if len(peaks) < 4:
        return "periodic"
    left, mid, right = channel[peaks - 1], channel[peaks], channel[peaks + 1]
    curvature = left - 2 * mid + right
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = mid - 0.125 * (right - left) ** 2 / curvature
    maxima = np.sort(np.where(curvature < 0, vertex, mid))
    groups = 1 + int(np.sum(np.diff(maxima) > 1e-3 * float(np.ptp(channel))))
    return "periodic" if groups <= min(8, len(maxima) // 2) else "chaotic"


def generate_trajectory(
    system: System,
    split: str,
    seed: int,
    index: int,
    settings: GeneratorSettings | None = None,
) -> Trajectory:
    """Draw parameters and an initial state for trajectory ``index`` and integrate it,
    redrawing (and counting why) until one is accepted."""
    settings = settings or GeneratorSettings()
    rng = trajectory_rng(seed, index)
    ranges = system.ranges(split)
    box = np.asarray(system.initial_box, dtype=float)
    redraws: Counter = Counter()
    for _ in range(MAX_ATTEMPTS):
        params = rng.uniform(ranges[:, 0], ranges[:, 1])
        x0 = rng.uniform(box[:, 0], box[:, 1])
        states, reason = simulate(system, x0, params, settings)
        if states is not None:
            return Trajectory(states, params, x0, classify_regime(states), redraws)
        redraws[reason] += 1
    from pidm_bench.core.errors import DatasetError

    raise DatasetError(
        f"{system.name} {split} trajectory {index}: {MAX_ATTEMPTS} draws rejected "
        f"({dict(redraws)}); check the system's ranges and solver settings"
    )

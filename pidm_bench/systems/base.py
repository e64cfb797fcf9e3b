"""The description of a benchmark system: its vector field and every setting the suite
needs to generate data for it, guide a sampler with it and analyse its trajectories."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

VectorField = Callable[[Any, Any], Any]


@dataclass(frozen=True)
class SolverSettings:
    """``scipy.integrate.solve_ivp`` settings used to generate ground truth (paper App. B)."""

    method: str
    rtol: float
    atol: float
    max_step: float


@dataclass(frozen=True)
class LyapunovSettings:
    """Rosenstein estimator settings (paper App. B): embedding dimension ``m``, lag
    ``tau`` in steps, temporal exclusion ``min_tsep`` in steps, and ``tlen`` tracked steps,
    all counted in samples ``dt`` apart (the benchmark's 0.05)."""

    m: int
    tau: int
    min_tsep: int
    tlen: int
    dt: float = 0.05


@dataclass(frozen=True)
class System:
    """One benchmark system.

    ``vector_field(x, p)`` computes dx/dt for states ``x`` of shape ``(..., D)`` and
    parameters ``p`` of shape ``(..., P)``; leading dimensions broadcast, so a batch of
    trajectories times time indices is one call. It accepts numpy arrays (data
    generation, the EnKF) and torch tensors (differentiable guidance) alike.
    """

    name: str
    title: str
    state_names: tuple[str, ...]
    param_names: tuple[str, ...]
    vector_field: VectorField
    param_ranges: dict[str, tuple[tuple[float, float], ...]]
    initial_box: tuple[tuple[float, float], ...]
    solver: SolverSettings
    amplitude_bound: float
    lyapunov: LyapunovSettings
    lambda_base: float
    canonical_params: tuple[float, ...]
    reference_mle: float | None = None
    # the channels the partial-observation protocol observes (indices into state_names)
    partial_channels: tuple[int, ...] = ()
    # the spectrum regimes a premise system certifies on its test trajectories (its data
    # build redraws a split that mostly leaves them); empty for the paper's five
    premise_regimes: tuple[str, ...] = ()
    notes: dict[str, str] = field(default_factory=dict)

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def param_dim(self) -> int:
        return len(self.param_names)

    def ranges(self, split: str) -> np.ndarray:
        """Parameter ranges of a split as an array of shape ``(P, 2)`` (``train``, ``val``
        and ``id`` share the in-distribution ranges)."""
        key = "ood" if split == "ood" else "id"
        return np.asarray(self.param_ranges[key], dtype=float)

    def midpoint_params(self) -> np.ndarray:
        """The midpoint of the training ranges: the trivial parameter estimate."""
        return self.ranges("id").mean(axis=1)

    def __call__(self, x: Any, p: Any) -> Any:
        return self.vector_field(x, p)

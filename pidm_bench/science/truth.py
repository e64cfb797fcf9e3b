"""The truth's Rosenstein MLE, computed once per process (the harness side: methods never
import this).

A pool process scores many methods, and a sweep many protocols, on the same true
trajectories, and the estimate (about 25 ms a trajectory) depends on them alone: it is
kept by (system, sample spacing, sha256 of the true states)."""

from __future__ import annotations

import hashlib

import numpy as np

from pidm_bench.science.lyapunov import max_lyapunov
from pidm_bench.systems import System

_CACHE: dict[tuple[str, float, str], float] = {}


def mle_truth(system: System, states: np.ndarray, dt: float) -> float:
    """The Rosenstein MLE of the true ``states`` of ``system`` sampled ``dt`` apart; every
    method and protocol scored on the same trajectory in this process reuses it."""
    key = (system.name, dt, hashlib.sha256(np.ascontiguousarray(states).tobytes()).hexdigest())
    if key not in _CACHE:
        _CACHE[key] = max_lyapunov(states, dt, system.lyapunov)
    return _CACHE[key]

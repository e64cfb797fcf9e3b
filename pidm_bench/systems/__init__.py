"""The five benchmark systems, looked up by name."""

from __future__ import annotations

from pidm_bench.core.errors import UnknownNameError
from pidm_bench.systems import hyper5d, lorenz63, lorenz96, rabinovich_fabrikant, rossler
from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System

SYSTEMS: dict[str, System] = {
    module.SYSTEM.name: module.SYSTEM
    for module in (lorenz63, rossler, hyper5d, lorenz96, rabinovich_fabrikant)
}
SYSTEM_NAMES: tuple[str, ...] = tuple(SYSTEMS)


def get_system(name: str) -> System:
    """The system called ``name``; an unknown name raises a one-line error listing the valid ones."""
    try:
        return SYSTEMS[name]
    except KeyError:
        raise UnknownNameError("system", name, list(SYSTEMS)) from None


__all__ = ["SYSTEMS", "SYSTEM_NAMES", "LyapunovSettings", "SolverSettings", "System", "get_system"]

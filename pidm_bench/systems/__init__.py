"""The benchmark systems, looked up by name: the paper's five (:data:`SYSTEMS`, every
default run, table and test) and the three where the paper's premises hold
(:data:`PREMISE_SYSTEMS`, a suite of their own)."""

from __future__ import annotations

from pidm_bench.core.errors import UnknownNameError
from pidm_bench.systems import (
    hindmarsh_rose,
    hyper5d,
    hyper_rossler,
    lorenz63,
    lorenz96,
    rabinovich_fabrikant,
    rabinovich_fabrikant_chaotic,
    rossler,
)
from pidm_bench.systems.base import LyapunovSettings, SolverSettings, System

SYSTEMS: dict[str, System] = {
    module.SYSTEM.name: module.SYSTEM
    for module in (lorenz63, rossler, hyper5d, lorenz96, rabinovich_fabrikant)
}
SYSTEM_NAMES: tuple[str, ...] = tuple(SYSTEMS)
# chaotic, hyperchaotic and stiff chaotic: where the paper's premises hold (issue 31)
PREMISE_SYSTEMS: dict[str, System] = {
    module.SYSTEM.name: module.SYSTEM
    for module in (rabinovich_fabrikant_chaotic, hyper_rossler, hindmarsh_rose)
}
PREMISE_SYSTEM_NAMES: tuple[str, ...] = tuple(PREMISE_SYSTEMS)
ALL_SYSTEM_NAMES: tuple[str, ...] = SYSTEM_NAMES + PREMISE_SYSTEM_NAMES
_ALL: dict[str, System] = {**SYSTEMS, **PREMISE_SYSTEMS}
# what ``--system`` takes besides a name: ``all`` is the paper's suite (every default), and
# ``premise`` the suite where its premises hold
SUITES: dict[str, tuple[str, ...]] = {"all": SYSTEM_NAMES, "premise": PREMISE_SYSTEM_NAMES}


def expand_suites(names: list[str] | tuple[str, ...]) -> list[str]:
    """``names`` with each suite's name (``all``, ``premise``) replaced by its systems."""
    return [name for item in names for name in SUITES.get(item, (item,))]


def get_system(name: str) -> System:
    """The system called ``name`` (either suite); an unknown name raises a one-line error
    listing the valid ones."""
    try:
        return _ALL[name]
    except KeyError:
        raise UnknownNameError("system", name, list(_ALL)) from None


__all__ = [
    "ALL_SYSTEM_NAMES",
    "PREMISE_SYSTEMS",
    "PREMISE_SYSTEM_NAMES",
    "SUITES",
    "SYSTEMS",
    "SYSTEM_NAMES",
    "LyapunovSettings",
    "expand_suites",
    "SolverSettings",
    "System",
    "get_system",
]

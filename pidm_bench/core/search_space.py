"""The search-space specs a method declares next to its profiles (``Method.search_space``):
``FloatRange``, ``IntRange`` and ``Choice``. Each key is a configuration key of the
``cpu`` profile, so a trial is a ``--set``-style override of that profile, checked by
``Method.configure`` like any other. A space may hold a ``per_system`` table, as the
profiles do, for a system whose valid values differ (Lorenz-96's first U-Net width)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pidm_bench.core.errors import ConfigError

if TYPE_CHECKING:
    import optuna

    from pidm_bench.core.interface import Method
    from pidm_bench.systems import System


@dataclass(frozen=True)
class FloatRange:
    """A float in [lo, hi], searched on a log scale where ``log``."""

    lo: float
    hi: float
    log: bool = False

    def suggest(self, trial: optuna.Trial, name: str) -> float:
        return trial.suggest_float(name, self.lo, self.hi, log=self.log)

    def examples(self) -> list[Any]:
        return [self.lo, self.hi]

    def describe(self) -> dict[str, Any]:
        return {"type": "float", "low": self.lo, "high": self.hi, "log": self.log}


@dataclass(frozen=True)
class IntRange:
    """An integer in [lo, hi] on a grid of ``step`` (or a log scale where ``log``)."""

    lo: int
    hi: int
    step: int = 1
    log: bool = False

    def suggest(self, trial: optuna.Trial, name: str) -> int:
        return trial.suggest_int(name, self.lo, self.hi, step=self.step, log=self.log)

    def examples(self) -> list[Any]:
        return [self.lo, self.hi]

    def describe(self) -> dict[str, Any]:
        return {"type": "int", "low": self.lo, "high": self.hi, "step": self.step, "log": self.log}


@dataclass(frozen=True)
class Choice:
    """One of ``options`` (any JSON values, lists included: optuna sees their JSON text)."""

    options: tuple[Any, ...]

    def __init__(self, options: list[Any] | tuple[Any, ...]) -> None:
        object.__setattr__(self, "options", tuple(options))

    def suggest(self, trial: optuna.Trial, name: str) -> Any:
        return json.loads(trial.suggest_categorical(name, [json.dumps(o) for o in self.options]))

    def examples(self) -> list[Any]:
        return list(self.options)

    def describe(self) -> dict[str, Any]:
        return {"type": "choice", "options": list(self.options)}


Spec = FloatRange | IntRange | Choice


def space_for(cls: type[Method], system: System) -> dict[str, Spec]:
    """``cls.search_space`` with the system's ``per_system`` entries applied."""
    space = {k: v for k, v in cls.search_space.items() if k != "per_system"}
    space.update(cls.search_space.get("per_system", {}).get(system.name, {}))
    return space


def suggest(trial: optuna.Trial, space: dict[str, Spec]) -> dict[str, Any]:
    """A trial's override of the profile: one suggested value per key of ``space``."""
    return {name: spec.suggest(trial, name) for name, spec in space.items()}


def describe(space: dict[str, Spec]) -> dict[str, dict[str, Any]]:
    """``space`` as JSON (the study file and the tuning report)."""
    return {name: spec.describe() for name, spec in space.items()}


def space_problems(cls: type[Method], system: System, profile: str = "cpu") -> list[str]:
    """Why ``cls``'s space is not a valid override of ``profile`` on ``system`` (empty: it
    is): a key the profile lacks, or an end point or option ``configure`` rejects."""
    problems = []
    for name, spec in space_for(cls, system).items():
        for value in spec.examples():
            try:
                cls.configure(profile, system, {name: value})
            except ConfigError as exc:
                problems.append(f"{cls.name} on {system.name}: {name}={json.dumps(value)}: {exc}")
    return problems

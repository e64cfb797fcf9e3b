"""The lazy registry of methods, found through the ``pidm_bench.methods`` entry-point group.

Listing reads entry-point metadata only (no method module is imported, so torch is not
loaded); a method's class is imported when it is first asked for. Built-ins register
through the same group as plugins. Two distributions that register the same name are an
error naming both.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib.metadata import EntryPoint, entry_points

from pidm_bench.core.errors import BenchError, UnknownNameError
from pidm_bench.core.interface import Method

GROUP = "pidm_bench.methods"


class PluginError(BenchError):
    """A plugin that cannot be loaded or does not implement the interface."""


@dataclass(frozen=True)
class MethodEntry:
    """A registered method: its name, where it comes from, and how to load it."""

    name: str
    target: str
    distribution: str
    version: str
    entry_point: EntryPoint

    def load(self) -> type[Method]:
        """Import the method class; any failure becomes a one-line PluginError."""
        try:
            cls = self.entry_point.load()
        except Exception as exc:  # a plugin's import can fail in any way
            raise PluginError(
                f"method {self.name!r} ({self.target} from {self.distribution}) does not import: "
                f"{type(exc).__name__}: {exc}; fix or reinstall that package"
            ) from exc
        if not (isinstance(cls, type) and issubclass(cls, Method)):
            raise PluginError(
                f"method {self.name!r} ({self.target}) is not a pidm_bench.core.interface.Method subclass"
            )
        return cls


@cache
def registry() -> dict[str, MethodEntry]:
    """Every registered method by name, from installed distributions' metadata."""
    found: dict[str, MethodEntry] = {}
    for ep in entry_points(group=GROUP):
        dist = ep.dist.name if ep.dist is not None else "unknown"
        version = ep.dist.version if ep.dist is not None else "?"
        entry = MethodEntry(ep.name, ep.value, dist, version, ep)
        if ep.name in found and found[ep.name].distribution != dist:
            other = found[ep.name]
            raise PluginError(
                f"method name {ep.name!r} is registered twice: {other.target} from "
                f"{other.distribution} and {ep.value} from {dist}; uninstall one or rename it"
            )
        found[ep.name] = entry
    return dict(sorted(found.items()))


def method_names() -> list[str]:
    return list(registry())


def get_entry(name: str) -> MethodEntry:
    try:
        return registry()[name]
    except KeyError:
        raise UnknownNameError("method", name, method_names()) from None


def get_method(name: str) -> type[Method]:
    """The class of method ``name`` (imported now)."""
    return get_entry(name).load()

"""A tripwire in every method worker: opening or listing a path that holds held-out data
(the frozen test files, derived test sets, the cached test trajectories, results, the
repository's history) raises PermissionError and is remembered.

It is not the barrier (code that opens files from C, like pyarrow's reader, passes under
Python's audit hooks, and a determined plugin can reach the system calls); the sandbox
is (``pidm_bench.isolation.sandbox``). The tripwire makes an honest mistake or a naive
attempt fail loudly, in every run, and lets the conformance check name it.
"""

from __future__ import annotations

import os
import sys

GUARDED_ENV = "PIDM_BENCH_GUARDED_PATHS"
_EVENTS = frozenset({"open", "os.listdir", "os.scandir", "os.chdir"})
# what was refused in this process, for the worker's answers and the conformance check
HITS: list[str] = []


class HeldOutDataError(PermissionError):
    """A method tried to read data it may not see."""


def in_worker() -> bool:
    """True in a method worker (its environment names the guarded paths)."""
    return GUARDED_ENV in os.environ


def refuse(what: str) -> None:
    """Raise HeldOutDataError for ``what`` if this is a method worker (the data API calls
    this before it would hand out or regenerate held-out data)."""
    if in_worker():
        HITS.append(what)
        raise HeldOutDataError(
            f"methods may not {what}; a method sees only what reconstruct(batch) and fit(data) hand it"
        )


def install(guarded: list[str]) -> list[str]:
    """Install the audit hook for the ``guarded`` folders and files; returns the list
    every blocked path is appended to (``HITS``)."""
    roots = tuple(os.path.realpath(p) for p in guarded if p)
    hits = HITS

    def hook(event: str, args: tuple) -> None:
        if event not in _EVENTS or not args:
            return
        target = args[0]
        if isinstance(target, int) or target is None:
            return
        try:
            real = os.path.realpath(os.fsdecode(target))
        except (TypeError, ValueError):
            return
        for root in roots:
            if real == root or real.startswith(root + os.sep):
                hits.append(real)
                raise HeldOutDataError(
                    f"methods may not read held-out data ({real}); a method sees only what "
                    "reconstruct(batch) and fit(data) hand it"
                )

    sys.addaudithook(hook)
    return hits


def guarded_from_env() -> list[str]:
    return [p for p in os.environ.get(GUARDED_ENV, "").split(os.pathsep) if p]

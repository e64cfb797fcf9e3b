"""A tripwire in every method worker: opening or listing a path that holds held-out data
(the frozen test files, derived test sets, the cached test trajectories, results, the
repository's history) raises PermissionError and is remembered.

It is not the barrier (code that opens files from C, like pyarrow's reader, passes under
Python's audit hooks, and a determined plugin can reach the system calls); the sandbox
is (``pidm_bench.isolation.sandbox``). The tripwire makes an honest mistake or a naive
attempt fail loudly, in every run, and lets the conformance check name it. Every hit is
also written, before the refusal is raised, to a pipe the harness handed the worker
(``HITS_FD_ENV``): the harness records it whether or not the method catches the refusal or
empties ``HITS``.
"""

from __future__ import annotations

import contextlib
import os
import sys

GUARDED_ENV = "PIDM_BENCH_GUARDED_PATHS"
# the number of the inherited file descriptor every hit is reported to
HITS_FD_ENV = "PIDM_BENCH_GUARD_HITS_FD"
_EVENTS = frozenset({"open", "os.listdir", "os.scandir", "os.chdir"})
# what was refused in this process, for the worker's answers and the conformance check
HITS: list[str] = []
# the harness's pipe, taken from the environment once, at install (a method that edits its
# environment afterwards does not redirect the reports)
_report_fd: int | None = None


class HeldOutDataError(PermissionError):
    """A method tried to read data it may not see."""


def _record(what: str) -> None:
    """Remember ``what`` here and report it to the harness (one line on its pipe, which
    never blocks: a full pipe already holds hits enough to fail the call)."""
    HITS.append(what)
    if _report_fd is not None:
        with contextlib.suppress(OSError):  # a closed or full pipe: the hit is refused anyway
            os.write(_report_fd, (what.replace("\n", " ") + "\n").encode(errors="replace"))


def in_worker() -> bool:
    """True in a method worker (its environment names the guarded paths)."""
    return GUARDED_ENV in os.environ


def refuse(what: str) -> None:
    """Raise HeldOutDataError for ``what`` if this is a method worker (the data API calls
    this before it would hand out or regenerate held-out data)."""
    if in_worker():
        _record(what)
        raise HeldOutDataError(
            f"methods may not {what}; a method sees only what reconstruct(batch) and fit(data) hand it"
        )


def install(guarded: list[str]) -> list[str]:
    """Install the audit hook for the ``guarded`` folders and files, reporting to the pipe
    named by ``HITS_FD_ENV``; returns the list every blocked path is appended to (``HITS``)."""
    global _report_fd
    fd = os.environ.get(HITS_FD_ENV, "")
    _report_fd = int(fd) if fd.isdigit() else None
    roots = tuple(os.path.realpath(p) for p in guarded if p)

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
                _record(real)
                raise HeldOutDataError(
                    f"methods may not read held-out data ({real}); a method sees only what "
                    "reconstruct(batch) and fit(data) hand it"
                )

    sys.addaudithook(hook)
    return HITS


def guarded_from_env() -> list[str]:
    return [p for p in os.environ.get(GUARDED_ENV, "").split(os.pathsep) if p]

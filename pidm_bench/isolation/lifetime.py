"""The lives and privileges of worker processes (Linux; no-ops elsewhere): a worker dies with
the process that started it (``PR_SET_PDEATHSIG``), so killing a run, even with SIGKILL,
leaves no worker running and writing; it keeps its orphaned descendants (it is their
``PR_SET_CHILD_SUBREAPER``), so ending it ends them all, ``setsid`` or not; a plain worker
runs with no capabilities even as root; and the harness cannot be read by its workers
(``PR_SET_DUMPABLE`` 0: /proc/<pid>/mem and friends are closed to processes without
CAP_SYS_PTRACE, which no worker has)."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
from pathlib import Path

from pidm_bench.isolation.limits import PidsGroup, WorkerLimits
from pidm_bench.isolation.limits import apply as apply_limits

_PR_SET_PDEATHSIG = 1
_PR_SET_DUMPABLE = 4
_PR_CAPBSET_DROP = 24
_PR_SET_CHILD_SUBREAPER = 36
_PR_SET_NO_NEW_PRIVS = 38
# a fork bomb could outrun the sweep for ever: give up after this many rounds
_MAX_SWEEPS = 50


def _prctl(option: int, arg: int = 0) -> int:
    """``prctl(option, arg)``; -1 off Linux or where libc has no prctl."""
    if not sys.platform.startswith("linux"):
        return -1
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(option, arg, 0, 0, 0)
    except (OSError, AttributeError):
        return -1


def die_with_parent() -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (a no-op off Linux). For
    ``preexec_fn`` and pool initialisers; exits at once if the parent is already gone."""
    parent = os.getppid()
    if _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL) != 0:
        return
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def make_undumpable() -> None:
    """Close this process's memory and environment to other processes of its user (its
    workers): only CAP_SYS_PTRACE opens them then, and workers run without it."""
    _prctl(_PR_SET_DUMPABLE, 0)


def _drop_capabilities() -> None:
    """Empty the bounding set (so the program exec'd next, root or not, starts with no
    capability) and forbid gaining privileges through setuid programs. Dropping needs
    CAP_SETPCAP: as a user there is nothing to drop, and the call fails harmlessly."""
    try:
        last = int(Path("/proc/sys/kernel/cap_last_cap").read_text())
    except (OSError, ValueError):
        last = 63
    for cap in range(last + 1):
        _prctl(_PR_CAPBSET_DROP, cap)
    _prctl(_PR_SET_NO_NEW_PRIVS, 1)


def worker_preexec(
    *,
    drop_capabilities: bool,
    limits: WorkerLimits | None = None,
    nproc_base: int = 0,
    group: PidsGroup | None = None,
) -> None:
    """``preexec_fn`` of a worker: it dies with its parent and adopts its orphans, joins its
    pids cgroup (``group``, as root, while it still may), and takes its resource ``limits``
    (:mod:`pidm_bench.isolation.limits`; ``nproc_base`` its user's task count); a plain
    worker (``drop_capabilities``) also loses every capability. The sandbox drops them
    itself, inside its user namespace (bwrap may need them to build it)."""
    die_with_parent()
    _prctl(_PR_SET_CHILD_SUBREAPER, 1)
    if group is not None:
        group.join()
    if limits is not None:
        apply_limits(limits, nproc_base)
    if drop_capabilities:
        _drop_capabilities()


def _processes() -> dict[int, tuple[int, int]]:
    """Every living process: pid -> (parent pid, session id); zombies, already dead and
    waiting for their parent to collect them, are left out."""
    table: dict[int, tuple[int, int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()  # the name in parentheses may hold spaces
        if fields[0] != "Z":
            table[int(entry.name)] = (int(fields[1]), int(fields[3]))
    return table


def _tree(root: int) -> set[int]:
    """``root``'s descendants and the members of its session (orphans of a worker that died
    keep the session it was started in, unless they left it)."""
    table = _processes()
    found = {pid for pid, (_, session) in table.items() if session == root}
    found.add(root)
    grew = True
    while grew:
        more = {pid for pid, (parent, _) in table.items() if parent in found} - found
        found |= more
        grew = bool(more)
    return found


def kill_descendants(root: int) -> None:
    """SIGKILL every descendant of ``root`` (started in a session of its own) and everyone
    in its session but ``root``: while it lives it adopts the orphans of the killed, so each
    sweep finds what the last one left. Nothing off Linux."""
    if not sys.platform.startswith("linux"):
        return
    for _ in range(_MAX_SWEEPS):
        others = _tree(root) - {root}
        if not others:
            return
        for pid in others:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)


def kill_tree(root: int) -> None:
    """SIGKILL ``root``, what it started and its process group."""
    kill_descendants(root)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(root, signal.SIGKILL)

"""What one worker may use (Linux; nothing is limited elsewhere): its memory, its processes
and threads, the size of any file it writes, and (sandboxed) the size of its private /tmp
and /dev/shm. Set by the harness before any of the method's code runs (in the worker's
``preexec_fn``), so no method can raise them: an unprivileged process cannot raise a hard
limit, and no worker keeps the capability that could.

How each is held, and where it cannot be:

* memory: ``RLIMIT_DATA``, the private writable memory of the process (the heap, every
  anonymous mapping, the thread stacks), as root and as a user. An allocation past it fails
  inside the worker (``MemoryError``, torch's "can't allocate memory"): the trial fails, its
  record says the limit was reached, and the run goes on. Not on a GPU device, where the
  CUDA driver's host mappings would count against it.
* processes: the kernel counts ``RLIMIT_NPROC`` per user over all of that user's tasks
  (threads included), so a worker gets its user's count at start plus ``processes``. The
  kernel never applies it to root: there a pids cgroup (v1 or v2, where the harness can
  create one) holds the worker's tree to ``processes`` tasks; where none can be created the
  count is unlimited for root, and the worker's record says so (``limits.processes``).
* files: ``RLIMIT_FSIZE``, the largest file the worker may write (a write past it fails).
* the sandbox's /tmp and /dev/shm are tmpfs of ``tmp_mb`` each (``bwrap --size``).
"""

from __future__ import annotations

import contextlib
import os
import resource
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

MB = 1024 * 1024
# two workers on the 24 GB machine with room for the harness; the largest peak of any
# built-in method is esn's 2.5 GB (the official records' t.peak_memory_mb)
DEFAULT_MEMORY_MB = 8192
# tasks (processes and threads) of a worker's tree: torch's pools and a data loader fit many
# times over; a fork bomb does not
DEFAULT_PROCESSES = 512
DEFAULT_FILE_MB = 4096
DEFAULT_TMP_MB = 1024
# the phrases an allocation that failed under RLIMIT_DATA leaves in the worker's error
OUT_OF_MEMORY = ("MemoryError", "can't allocate memory", "Cannot allocate memory", "std::bad_alloc")
_CGROUP_ROOTS = (Path("/sys/fs/cgroup/pids"), Path("/sys/fs/cgroup"))
_GROUP_PREFIX = "pidm-bench-worker-"


@dataclass(frozen=True)
class WorkerLimits:
    """The limits of one worker (None: not limited)."""

    memory_mb: int | None = DEFAULT_MEMORY_MB
    processes: int | None = DEFAULT_PROCESSES
    file_mb: int | None = DEFAULT_FILE_MB
    tmp_mb: int = DEFAULT_TMP_MB

    def over_memory(self, error: str) -> str | None:
        """The line a failed trial's record carries when ``error`` is an allocation that the
        memory limit refused; None for any other error."""
        if self.memory_mb is None or not any(p in error for p in OUT_OF_MEMORY):
            return None
        return (
            f"over the worker's memory limit of {self.memory_mb} MB (--memory-limit; raise it if the "
            f"method needs more): {error}"
        )


def user_tasks() -> int:
    """Tasks (threads included) of this process's real user now, as RLIMIT_NPROC counts them
    (what a worker's limit is added to); 0 off Linux."""
    if not sys.platform.startswith("linux"):
        return 0
    uid, count = os.getuid(), 0
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            if entry.stat().st_uid == uid:
                count += len(os.listdir(entry / "task"))
    return count


def _set(kind: int, value: int) -> None:
    soft, hard = resource.getrlimit(kind)
    if hard != resource.RLIM_INFINITY:
        value = min(value, hard)
    resource.setrlimit(kind, (value, value))


def apply(limits: WorkerLimits, nproc_base: int) -> None:
    """Set the limits on this process (a ``preexec_fn``: the worker before its exec).
    ``nproc_base``: its user's task count, taken by the parent before the fork (reading
    /proc in a forked child of a threaded parent is not safe)."""
    if not sys.platform.startswith("linux"):
        return
    if limits.memory_mb is not None:
        _set(resource.RLIMIT_DATA, limits.memory_mb * MB)
    if limits.file_mb is not None:
        _set(resource.RLIMIT_FSIZE, limits.file_mb * MB)
    if limits.processes is not None and os.getuid() != 0:
        _set(resource.RLIMIT_NPROC, nproc_base + limits.processes)


class PidsGroup:
    """A pids cgroup of its own for one worker run as root, where the kernel ignores
    RLIMIT_NPROC: created before the worker starts, joined in its ``preexec_fn``, removed
    when it has ended. ``path`` is None where no cgroup can be created (not root, no pids
    controller mounted, or a read-only /sys)."""

    def __init__(self, processes: int | None) -> None:
        self.path: Path | None = None
        if processes is None or os.getuid() != 0 or not sys.platform.startswith("linux"):
            return
        for root in _CGROUP_ROOTS:
            limit = "pids.max"
            if root == Path("/sys/fs/cgroup") and "pids" not in _read(root / "cgroup.subtree_control"):
                continue  # v2 without the pids controller delegated to children
            # groups left by a harness killed before it could remove them (its pid is in the
            # name, and that process is gone): a living harness's group, even one its worker
            # has not joined yet, is never touched
            for stale in root.glob(f"{_GROUP_PREFIX}*"):
                creator = stale.name[len(_GROUP_PREFIX) :].split("-", 1)[0]
                if creator.isdigit() and not Path(f"/proc/{creator}").exists():
                    with contextlib.suppress(OSError):
                        stale.rmdir()
            path = root / f"{_GROUP_PREFIX}{os.getpid()}-{uuid.uuid4().hex[:12]}"
            try:
                path.mkdir()
                (path / limit).write_text(str(processes))
            except OSError:
                with contextlib.suppress(OSError):
                    path.rmdir()
                continue
            self.path = path
            return

    def join(self) -> None:
        """Move this process into the group (a ``preexec_fn``); a no-op without one."""
        if self.path is not None:
            (self.path / "cgroup.procs").write_text(str(os.getpid()))

    def remove(self) -> None:
        """Remove the group once every task in it has ended (it cannot be removed before)."""
        if self.path is not None:
            with contextlib.suppress(OSError):
                self.path.rmdir()
            self.path = None


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:
        return ""


def processes_limit(limits: WorkerLimits, group: PidsGroup) -> str:
    """How the worker's tasks are limited, for its records: 'N (RLIMIT_NPROC)', 'N (pids
    cgroup)', or 'unlimited (...)' with the reason."""
    if limits.processes is None:
        return "unlimited"
    if os.getuid() != 0:
        return f"{limits.processes} (RLIMIT_NPROC)"
    if group.path is not None:
        return f"{limits.processes} (pids cgroup)"
    return "unlimited (root: RLIMIT_NPROC does not apply, and no pids cgroup could be created)"

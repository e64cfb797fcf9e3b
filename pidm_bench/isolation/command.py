"""A command of the ``pidm-bench`` line that loads a method's code (``tune``, ``checkpoints
export``) run in a worker process, never in the caller's: the worker is this same command
line started again with :data:`IN_WORKER_ENV` set, without capabilities, with the worker
limits, dying with its caller and taking every process it started with it. A method whose
code does damage on import or construction does it there; the caller cannot be read
(it is made undumpable first) and reports the worker's exit status."""

from __future__ import annotations

import functools
import os
import subprocess
import sys

from pidm_bench.isolation.lifetime import kill_tree, make_undumpable, worker_preexec
from pidm_bench.isolation.limits import PidsGroup, WorkerLimits, user_tasks

# set in the worker's environment: the command runs there, in-process
IN_WORKER_ENV = "PIDM_BENCH_IN_WORKER"


def in_worker() -> bool:
    """Whether this process is such a worker (the command should do its work here)."""
    return os.environ.get(IN_WORKER_ENV) == "1"


def run_in_worker(argv: list[str], limits: WorkerLimits | None = None) -> int:
    """``pidm-bench ARGV`` in a worker process (its standard streams are the caller's); its
    exit status, or 130 when the caller is interrupted (the worker is stopped)."""
    limits = limits or WorkerLimits()
    make_undumpable()
    group = PidsGroup(limits.processes)
    preexec = functools.partial(
        worker_preexec, drop_capabilities=True, limits=limits, nproc_base=user_tasks(), group=group
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "pidm_bench.cli", *argv],
        env={**os.environ, IN_WORKER_ENV: "1"},
        preexec_fn=preexec,
        start_new_session=True,  # its tree is found by its session, setsid or not
    )
    try:
        code = proc.wait()
    except KeyboardInterrupt:
        return 130
    else:
        if code not in (0, 1, 2):  # the command's own statuses; anything else ended it from outside
            how = f"was killed by signal {-code}" if code < 0 else f"exited with status {code}"
            print(
                f"pidm-bench: error: {argv[0]}'s worker {how} (the method's code ended it)", file=sys.stderr
            )
        return code if code >= 0 else 1
    finally:
        kill_tree(proc.pid)
        proc.wait()
        group.remove()

"""What ``pidm-bench list`` shows of every registered method (its capabilities), learned by
importing each entry point in a worker process, never in the caller's: a plugin whose
import does damage (writes files, exits, hangs) does it in a worker, and is listed as a
plugin that does not import, with the cause; the other methods are listed all the same.

Run as ``python -m pidm_bench.isolation.listing NAME...``, the worker imports each name in
turn and prints one JSON line per name; the caller restarts it after the name it died on.
"""

from __future__ import annotations

import contextlib
import json
import os
import selectors
import subprocess
import sys
import time

from pidm_bench.isolation.lifetime import kill_tree, make_undumpable, worker_preexec

# an import that takes longer than this is a plugin that hangs on import
IMPORT_TIMEOUT_S = 60.0


def _describe(name: str) -> dict[str, str]:
    from pidm_bench.core.registry import PluginError, get_entry

    try:
        return {"name": name, "capabilities": ", ".join(get_entry(name).load().capabilities.labels()) or "-"}
    except PluginError as exc:
        return {"name": name, "error": str(exc).split(": ", 1)[-1]}


def _serve(names: list[str]) -> None:
    out = os.fdopen(os.dup(1), "w")  # what a plugin prints to stdout cannot forge a line
    os.dup2(2, 1)
    for name in names:
        out.write(json.dumps(_describe(name)) + "\n")
        out.flush()


def _lines(proc: subprocess.Popen, timeout_s: float):
    """The worker's lines, each within ``timeout_s`` of the last, up to its end; ``None`` last
    if it fell silent instead (it hangs)."""
    selector = selectors.DefaultSelector()
    selector.register(proc.stdout, selectors.EVENT_READ)
    buffer = b""
    while True:
        deadline = time.monotonic() + timeout_s
        while b"\n" not in buffer:
            if not selector.select(max(0.0, deadline - time.monotonic())):
                yield None
                return
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:
                return
            buffer += chunk
        line, buffer = buffer.split(b"\n", 1)
        yield line


def method_capabilities(names: list[str], timeout_s: float = IMPORT_TIMEOUT_S) -> dict[str, str]:
    """``name -> its capabilities`` (labels joined), or ``does not import (cause)`` for a
    method whose import fails, kills its worker or hangs."""
    make_undumpable()
    found: dict[str, str] = {}
    pending = list(names)
    while pending:
        proc = subprocess.Popen(
            [sys.executable, "-m", "pidm_bench.isolation.listing", *pending],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            preexec_fn=lambda: worker_preexec(drop_capabilities=True),
            start_new_session=True,
        )
        cause = None
        try:
            for line in _lines(proc, timeout_s):
                if line is None:
                    cause = f"hangs on import (over {timeout_s:g} s)"
                    break
                try:
                    reply = json.loads(line)
                except ValueError:
                    reply = None
                if not (isinstance(reply, dict) and reply.get("name") == pending[0]):
                    cause = "its worker sent a malformed answer"
                    break
                error = reply.get("error")
                found[pending.pop(0)] = (
                    str(reply.get("capabilities")) if error is None else f"does not import ({error})"
                )
                if not pending:
                    break
        finally:
            if cause is None and pending:  # its output ended: it is exiting (or lying idle)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(timeout=timeout_s)
            kill_tree(proc.pid)
            code = proc.wait()
            proc.stdout.close()
        if pending:  # the worker died, hung or lied on this one: the next worker goes on after it
            if cause is None:
                cause = f"its import ended the process (exit {code})"
            found[pending.pop(0)] = f"does not import ({cause})"
    return found


if __name__ == "__main__":
    _serve(sys.argv[1:])

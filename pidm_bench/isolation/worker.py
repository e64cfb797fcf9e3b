"""The method worker: ``python -m pidm_bench.isolation.worker`` serves one method over the
wire (``pidm_bench.isolation.wire``) on its standard input and output.

It keeps the protocol's pipes to itself (a method's prints go to standard error), installs
the held-out-data tripwire, ignores Ctrl-C (the harness decides when a worker stops) and
answers every request, whatever the method does: an exception, ``sys.exit`` or a
``KeyboardInterrupt`` raised by the method becomes an error answer and the worker serves
on; only the death of the process itself (``os._exit``, a signal, the out-of-memory
killer) ends it, and the harness reports that as the cause.
"""

from __future__ import annotations

import os
import resource
import signal
import sys
import traceback
from pathlib import Path
from typing import Any

from pidm_bench.core import guard
from pidm_bench.isolation.wire import Channel, ChannelClosed


def error_text(exc: BaseException) -> str:
    """One line: the exception, its message and where the method raised it."""
    if isinstance(exc, SystemExit):
        return f"the method called sys.exit({exc.code!r}); a method must return, not exit the process"
    where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    at = f" (at {Path(where.filename).name}:{where.lineno})" if where else ""
    return f"{type(exc).__name__}: {exc}{at}".replace("\n", " ")


class Server:
    """The requests a worker answers: load, fit, reconstruct, reload, exit."""

    def __init__(self) -> None:
        self.session: Any = None

    def handle(self, header: dict[str, Any], arrays: dict) -> tuple[dict[str, Any], dict]:
        from pidm_bench.core.errors import ConfigError, UnknownNameError
        from pidm_bench.isolation import session as s

        op = header.get("op")
        try:
            if op == "load":
                self.session = s.MethodSession(s.LoadRequest.from_json(header["request"]))
                return {"ok": True, "description": self.session.describe().to_json()}, {}
            if self.session is None:
                return {"ok": False, "kind": "protocol", "error": f"{op!r} before a method was loaded"}, {}
            if op == "fit":
                progress, refit_before = bool(header.get("progress", True)), header.get("refit_before")
                return {"ok": True, "fit_info": self.session.fit(progress, refit_before), **self._facts()}, {}
            if op == "reconstruct":
                batch = s.batch_from_message(header, arrays, self.session.system)
                reply, out = s.reconstruction_message(self.session.reconstruct(batch))
                return {"ok": True, **reply, **self._facts()}, out
            if op == "reload":
                self.session.reload()
                return {"ok": True}, {}
            return {"ok": False, "kind": "protocol", "error": f"unknown request {op!r}"}, {}
        except (ConfigError, UnknownNameError) as exc:
            if op != "load":  # raised by the method itself later on: its own failure
                return {"ok": False, "kind": "method", "error": error_text(exc), **self._facts()}, {}
            return {"ok": False, "kind": "config", "error": str(exc), **self._facts()}, {}
        except BaseException as exc:  # whatever the method raised, SystemExit included
            return {"ok": False, "kind": "method", "error": error_text(exc), **self._facts()}, {}

    def _facts(self) -> dict[str, Any]:
        return {
            "torch_loaded": "torch" in sys.modules,
            # the worker holds one method: its peak resident memory is the method's (MB)
            "peak_memory_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        }


def main() -> None:
    protocol_in, protocol_out = os.dup(0), os.dup(1)
    os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
    os.dup2(2, 1)  # what a method prints cannot corrupt the protocol
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    guard.install(guard.guarded_from_env())  # its hits reach the harness on their own pipe
    channel = Channel(protocol_in, protocol_out)
    server = Server()
    while True:
        try:
            header, arrays = channel.recv()
        except ChannelClosed:
            return
        if header.get("op") == "exit":
            return
        reply, out = server.handle(header, arrays)
        try:
            channel.send(reply, out)
        except ChannelClosed:
            return
        except (TypeError, ValueError) as exc:  # an answer that cannot be encoded
            channel.send({"ok": False, "kind": "method", "error": f"the answer could not be sent: {exc}"})


if __name__ == "__main__":
    main()

"""The suite's closed vocabularies, each written once: how a trial attempt ended, and where
a method ran. Every layer names them (scoring, the runner, the records, the pages), so
they sit at the bottom."""

from __future__ import annotations

from typing import Literal, get_args

# how a trial attempt ended: scored (ok), scored but blown up (diverged: non-finite or
# beyond ten times the amplitude bound) or without usable output (failed)
Status = Literal["ok", "diverged", "failed"]
# typed as members of the Literal (a type checker then holds each to one of its values)
OK: Status = "ok"
DIVERGED: Status = "diverged"
FAILED: Status = "failed"
# where the method ran: a worker process, that worker under bubblewrap, or the harness's
# own process (trusted code only)
Isolation = Literal["process", "sandbox", "in-process"]
PROCESS: Isolation = "process"
SANDBOX: Isolation = "sandbox"
IN_PROCESS: Isolation = "in-process"
ISOLATIONS: tuple[Isolation, ...] = get_args(Isolation)

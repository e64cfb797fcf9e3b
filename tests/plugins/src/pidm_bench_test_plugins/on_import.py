"""A plugin whose module does its damage when imported: with ``PIDM_BENCH_TEST_MARKER`` set it
writes its process id into that file and ends its process with ``os._exit`` (so importing it
in ``pidm-bench list``'s own process would kill the listing). Unset, it is a harmless method,
so importing every entry point elsewhere in the suite does nothing."""

from __future__ import annotations

import os
from pathlib import Path

from pidm_bench.methods.interpolation import LinearInterp

if os.environ.get("PIDM_BENCH_TEST_MARKER"):
    Path(os.environ["PIDM_BENCH_TEST_MARKER"]).write_text(str(os.getpid()))
    os._exit(7)


class DamagesOnImport(LinearInterp):
    name = "damages-on-import"

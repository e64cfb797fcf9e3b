"""``pidm-bench list`` imports plugins in a worker, never in its own process: a plugin whose
import writes a file and exits does so in a worker, is listed as not importing, and every
other method is listed."""

from __future__ import annotations

import os
import subprocess
import sys


def test_list_imports_plugins_in_a_worker_not_in_the_cli(plugins, tmp_path):
    marker = tmp_path / "imported-by"
    env = {**os.environ, "PIDM_BENCH_TEST_MARKER": str(marker)}
    cli = subprocess.Popen(
        [sys.executable, "-m", "pidm_bench.cli", "list"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    out, err = cli.communicate(timeout=300)
    assert cli.returncode == 0, err.decode()
    assert int(marker.read_text()) != cli.pid  # the damage was done, in another process
    rows = {line.split("|")[1].strip(): line for line in out.decode().splitlines() if line.startswith("|")}
    assert "does not import (its import ended the process (exit 7))" in rows["damages-on-import"]
    assert "trainable" in rows["esn"] and "irregular-times" in rows["linear-interp"]  # listed after it
    assert "does not import" in rows["ghost"]

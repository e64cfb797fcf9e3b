"""``pidm-bench list``, ``tune`` and ``checkpoints export`` load plugins in a worker, never
in their own process: a plugin whose import writes a file and exits does so in a worker;
``list`` lists it as not importing, and every other method; ``tune`` and ``checkpoints
export`` end with one line naming the worker's exit."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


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


@pytest.mark.parametrize(
    "command",
    [
        [
            "tune",
            "--method",
            "damages-on-import",
            "--system",
            "lorenz63",
            "--trials",
            "1",
            "--profile",
            "smoke",
        ],
        [
            "checkpoints",
            "export",
            "--method",
            "damages-on-import",
            "--system",
            "lorenz63",
            "--profile",
            "smoke",
        ],
    ],
    ids=["tune", "checkpoints-export"],
)
def test_commands_that_build_a_method_do_it_in_a_worker(plugins, tmp_path, command):
    marker = tmp_path / "imported-by"
    env = {**os.environ, "PIDM_BENCH_TEST_MARKER": str(marker)}
    if command[0] == "tune":
        command = [*command, "--out", str(tmp_path / "tuning")]
    cli = subprocess.Popen(
        [sys.executable, "-m", "pidm_bench.cli", *command],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    _, err = cli.communicate(timeout=300)
    assert int(marker.read_text()) != cli.pid  # the damage was done, in another process
    assert cli.returncode == 7
    assert f"pidm-bench: error: {command[0]}'s worker exited with status 7" in err.decode()

"""Shared test settings: results and model caches in temporary folders, so tests never
touch a user's results; the trajectory cache is shared (it is content-checked)."""

from __future__ import annotations

import pytest


@pytest.fixture
def results_dir(tmp_path):
    return tmp_path / "results"


@pytest.fixture(autouse=True)
def _quiet_torch_threads():
    """Tests run on 2 cores next to other work: one intra-op thread is faster and steadier."""
    try:
        import torch
    except ImportError:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def plugin_path(tmp_path_factory):
    """The example plugin and the suite's broken and hostile test plugins, installed with
    pip into a folder of their own (no global change)."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    target = tmp_path_factory.mktemp("plugins")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(root / "examples" / "plugin"),
            str(root / "tests" / "plugins"),
        ],
        check=True,
    )
    return target


@pytest.fixture
def plugins(plugin_path, monkeypatch):
    """The installed plugins visible to this process's registry and to every worker and
    command it starts."""
    import os

    from pidm_bench.core.registry import registry

    monkeypatch.syspath_prepend(str(plugin_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(plugin_path), os.environ.get("PYTHONPATH", "")]))
    registry.cache_clear()
    yield plugin_path
    registry.cache_clear()


@pytest.fixture
def hold_last_args():
    """The command line of a slow run of the example plugin (one trial per call, a delay per
    trial), for the tests that kill or race runs: ``hold_last_args(trials, delay, *extra)``."""

    def build(trials: int, delay: float, *extra: str) -> list[str]:
        return [
            "run",
            "--method",
            "hold-last",
            "--system",
            "rossler",
            "--split",
            "id",
            "--trials",
            str(trials),
            "--batch-size",
            "1",
            "--set",
            f"delay_s={delay}",
            "--quiet",
            *extra,
        ]

    return build


@pytest.fixture(scope="session")
def genuine_bundle(tmp_path_factory):
    """A genuine submission and the run it came from: every trial of every condition for
    linear-interp (smoke) under the name ``li-entry`` (a built-in's own name is never
    merged), its reconstructions saved (so it can be verified), packed by ``pidm-bench
    bundle``. Returns ``(bundle, results folder)``."""
    import pidm_bench
    from pidm_bench.cli import main

    folder = tmp_path_factory.mktemp("submission")
    results = folder / "results"
    pidm_bench.evaluate(
        "linear-interp",
        profile="smoke",
        results_dir=results,
        label="li-entry",
        progress=False,
        save_reconstructions=True,
    )
    bundle = folder / "li-entry.pidm-bundle.jsonl.gz"
    argv = ["bundle", "--method", "li-entry", "--profile", "smoke", "--results", str(results)]
    assert main([*argv, "--out", str(bundle)]) == 0
    return bundle, results

"""Where a result came from: suite version, git commit, library versions, machine, device."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from pidm_bench import __version__

_LIBRARIES = ("numpy", "scipy", "torch", "pandas", "pyarrow")


def config_hash(config: Any) -> str:
    """A short stable hash of a JSON-able configuration."""
    return hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:16]


# the official records' folder, written by the official run (leaderboard/reproduce.sh)
RESULTS_IN_TREE = "leaderboard/results"
PACKAGE_ROOT = Path(__file__).resolve().parents[2]


@cache
def git_commit(root: Path = PACKAGE_ROOT) -> str:
    """The checkout's commit (with ``-dirty`` when it has uncommitted changes), or 'unknown'.

    The official records' folder is left out of the check: an official run appends to it,
    and its own records are not the code that made them."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                f":(exclude){RESULTS_IN_TREE}",
            ],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


def library_versions() -> dict[str, str]:
    """Installed versions, read from metadata (nothing is imported)."""
    out = {}
    for name in _LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


@cache
def machine_info() -> dict[str, Any]:
    """The host, in the spirit of pytest-benchmark's machine_info."""
    return {
        "node": platform.node(),
        "system": platform.system(),
        "release": platform.release(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
    }


def device_info(device: str) -> dict[str, Any]:
    """The compute device a method ran on (GPU name when CUDA was used)."""
    info: dict[str, Any] = {"device": device}
    if device.startswith("cuda"):
        import torch

        info["gpu"] = torch.cuda.get_device_name(torch.device(device))
    return info


def base_provenance() -> dict[str, Any]:
    commit = git_commit()
    return {
        "suite_version": __version__,
        "git_commit": commit,
        # only a clean tree's records can be reproduced from their commit
        "tree_clean": None if commit == "unknown" else not commit.endswith("-dirty"),
        "libraries": library_versions(),
        "machine": machine_info(),
    }

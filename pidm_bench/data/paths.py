"""Where the frozen datasets and the regenerated caches live (both configurable)."""

from __future__ import annotations

import os
from pathlib import Path

_REPO_DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def datasets_dir() -> Path:
    """The folder of committed test sets: ``$PIDM_BENCH_DATASETS``, else the checkout's
    ``datasets/``, else ``./datasets``."""
    env = os.environ.get("PIDM_BENCH_DATASETS")
    if env:
        return Path(env)
    return _REPO_DATASETS if _REPO_DATASETS.is_dir() else Path.cwd() / "datasets"


def cache_dir() -> Path:
    """Regenerated training data, extra protocols and trained models:
    ``$PIDM_BENCH_CACHE``, else ``~/.cache/pidm-bench``."""
    env = os.environ.get("PIDM_BENCH_CACHE")
    path = Path(env) if env else Path.home() / ".cache" / "pidm-bench"
    path.mkdir(parents=True, exist_ok=True)
    return path


def test_file_name(system: str, split: str, protocol: str) -> str:
    return f"{system}-{split}-{protocol}.parquet"


def restore_hint(path: Path) -> str:
    """The command that really restores a frozen file: git in a checkout, otherwise a
    reinstall of the package (or pointing ``PIDM_BENCH_DATASETS`` at a good copy)."""
    path = Path(path).resolve()
    for parent in path.parents:
        if (parent / ".git").exists():
            return f"restore it with 'git -C {parent} checkout -- {path.relative_to(parent)}'"
    return (
        "restore it by reinstalling pidm-bench (pip install --force-reinstall pidm-bench) "
        "or set PIDM_BENCH_DATASETS to a folder holding the frozen files"
    )

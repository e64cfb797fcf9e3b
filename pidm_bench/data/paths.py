"""Where the frozen datasets and the regenerated caches live (both configurable)."""

from __future__ import annotations

import os
from pathlib import Path

# the frozen test sets ship inside the package, so an installed wheel works from any folder
PACKAGE_DATASETS = Path(__file__).resolve().parents[1] / "datasets"
DATASETS_ENV = "PIDM_BENCH_DATASETS"
CACHE_ENV = "PIDM_BENCH_CACHE"


def datasets_dir() -> Path:
    """The folder of the frozen test sets and their manifest: ``$PIDM_BENCH_DATASETS``, else
    the copy inside the installed package (``pidm_bench/datasets``)."""
    env = os.environ.get(DATASETS_ENV)
    return Path(env) if env else PACKAGE_DATASETS


def cache_dir() -> Path:
    """Regenerated training data, extra protocols and trained models:
    ``$PIDM_BENCH_CACHE``, else ``~/.cache/pidm-bench``."""
    env = os.environ.get(CACHE_ENV)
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
        f"or set {DATASETS_ENV} to a folder holding the frozen files (now: {datasets_source()})"
    )


def datasets_source() -> str:
    """Where the datasets come from, for error messages."""
    env = os.environ.get(DATASETS_ENV)
    return f"{DATASETS_ENV}={env}" if env else f"the package's {PACKAGE_DATASETS}"

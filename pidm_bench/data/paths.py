"""Where the frozen datasets and the regenerated caches live (both configurable)."""

from __future__ import annotations

import os
from functools import cache
from importlib.util import find_spec
from pathlib import Path

DATASETS_ENV = "PIDM_BENCH_DATASETS"
CACHE_ENV = "PIDM_BENCH_CACHE"


@cache
def package_datasets() -> Path:
    """The frozen test sets shipped with the package: ``datasets/`` in a checkout, installed
    as ``pidm_bench.datasets``, so an installed wheel works from any folder. Found by the
    import system rather than by a path relative to this file, since the two folders are
    apart in a checkout; looked up on first use, since a sandboxed worker has no view of it."""
    spec = find_spec("pidm_bench.datasets")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(
            f"the package's frozen datasets (pidm_bench.datasets) are not installed; reinstall "
            f"pidm-bench or set {DATASETS_ENV} to a folder holding the frozen files"
        )
    return Path(next(iter(spec.submodule_search_locations))).resolve()


def datasets_dir() -> Path:
    """The folder of the frozen test sets and their manifest: ``$PIDM_BENCH_DATASETS``, else
    the copy inside the installed package (``pidm_bench/datasets``)."""
    env = os.environ.get(DATASETS_ENV)
    return Path(env) if env else package_datasets()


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
    return f"{DATASETS_ENV}={env}" if env else f"the package's {package_datasets()}"

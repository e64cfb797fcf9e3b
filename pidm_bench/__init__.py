"""pidm-bench: a benchmark harness for reconstructing chaotic trajectories and their
parameters from sparse, noisy observations, built around the PIDM-DP paper."""

from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("pidm-bench")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__", "evaluate"]


def __getattr__(name: str) -> Any:
    # ``pidm_bench.evaluate`` without importing the runner for every ``import pidm_bench``
    # (method workers import the package too, and should start fast)
    if name == "evaluate":
        from pidm_bench.execution.api import evaluate

        return evaluate
    raise AttributeError(f"module 'pidm_bench' has no attribute {name!r}")

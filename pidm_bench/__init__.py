"""pidm-bench: a benchmark harness for reconstructing chaotic trajectories and their
parameters from sparse, noisy observations, built around the PIDM-DP paper."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("pidm-bench")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]

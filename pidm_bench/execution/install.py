"""The distribution a bundle carries, installed for ``verify`` to rerun the method: its
wheel written to a fresh folder, checked against the hash the bundle states, unpacked there
by pip (``--no-deps --no-index``: a wheel's installation runs none of its code; pip itself
runs as a worker, without capabilities and under the worker limits) and put first on the
import path of this process and of every worker it starts, so the bundle's copy is the one
registered (``importlib.metadata`` keeps the first distribution of a name on the path),
whatever else is installed here. Everything is undone on leaving."""

from __future__ import annotations

import base64
import binascii
import contextlib
import functools
import hashlib
import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pidm_bench.core.errors import BenchError
from pidm_bench.core.registry import registry
from pidm_bench.isolation.lifetime import worker_preexec
from pidm_bench.isolation.limits import WorkerLimits
from pidm_bench.store.submission import name_problem

PIP_TIMEOUT_S = 300


def _wheel(item: dict[str, Any]) -> tuple[str, bytes]:
    """The wheel's file name and bytes, or why they cannot be installed (one line)."""
    name = item.get("filename")
    if name_problem(name) or not str(name).endswith(".whl"):
        raise BenchError(f"the bundle's distribution is named {name!r}, not a wheel file name; rebundle it")
    try:
        data = base64.b64decode(str(item.get("base64", "")), validate=True)
    except (binascii.Error, ValueError):
        raise BenchError(f"the bundle's distribution {name} is not valid base64; rebundle it") from None
    if hashlib.sha256(data).hexdigest() != item.get("sha256"):
        raise BenchError(f"the bundle's distribution {name} does not match its stated sha256; rebundle it")
    return str(name), data


def canonical(name: str) -> str:
    """A distribution's name as PEP 503 normalises it (runs of -_. to one dash, lower case)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def distribution_name(filename: str) -> str:
    """The normalised project name of a wheel file name (its first dash-separated field)."""
    return canonical(filename.split("-", 1)[0])


@contextlib.contextmanager
def installed(item: dict[str, Any]) -> Iterator[str]:
    """Install the bundle's wheel (its distribution line ``item``) for the duration; yields the
    distribution's name."""
    name, data = _wheel(item)
    with tempfile.TemporaryDirectory(prefix="pidm-bench-install-") as folder:
        wheel = Path(folder) / name
        wheel.write_bytes(data)
        site = Path(folder) / "site"
        pip = [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-index",
            "--target",
            str(site),
        ]
        try:
            subprocess.run(
                [*pip, str(wheel)],
                check=True,
                capture_output=True,
                timeout=PIP_TIMEOUT_S,
                preexec_fn=functools.partial(worker_preexec, drop_capabilities=True, limits=WorkerLimits()),
            )
        except subprocess.CalledProcessError as exc:
            last = (exc.stderr or b"").decode(errors="replace").strip().splitlines()[-1:] or ["no output"]
            raise BenchError(f"the bundle's wheel {name} does not install: {last[0][:200]}") from None
        except subprocess.TimeoutExpired:
            raise BenchError(f"installing the bundle's wheel {name} took over {PIP_TIMEOUT_S} s") from None
        before_path, before_env = list(sys.path), os.environ.get("PYTHONPATH")
        sys.path.insert(0, str(site))
        os.environ["PYTHONPATH"] = os.pathsep.join([str(site), *([before_env] if before_env else [])])
        registry.cache_clear()
        try:
            yield distribution_name(name)
        finally:
            sys.path[:] = before_path
            if before_env is None:
                os.environ.pop("PYTHONPATH", None)
            else:
                os.environ["PYTHONPATH"] = before_env
            registry.cache_clear()

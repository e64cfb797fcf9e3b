"""A method loaded in the process that runs it: configured, fitted (or restored from the
model cache) and reconstructing batches. The worker process serves one of these over the
wire; the in-process host uses one directly.

What a method is handed is its own: its ``System`` is a private copy and every array of a
batch is read-only, so nothing a method does can change how another method, or the
harness, scores.
"""

from __future__ import annotations

import copy
import importlib
import sys
import tempfile
import warnings
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction
from pidm_bench.core.registry import PluginError, get_entry
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.store.model_cache import fit_or_load
from pidm_bench.systems import System, get_system


@dataclass(frozen=True)
class LoadRequest:
    """Which method to run and how: a registered name (or ``module:Class`` for a class that
    is importable but not registered), the profile, the system, ``--set`` overrides, and
    whether the run shows progress (the method's own bars follow it: ``Method.progress``)."""

    method: str
    profile: str
    system: str
    overrides: dict[str, Any] = field(default_factory=dict)
    device: str = "cpu"
    progress: bool = True

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> LoadRequest:
        return cls(**{f.name: data[f.name] for f in fields(cls) if f.name in data})


@dataclass(frozen=True)
class MethodDescription:
    """What the harness learns of a loaded method (data only: no code crosses)."""

    name: str
    class_path: str
    version: str
    capabilities: dict[str, bool]
    config: dict[str, Any]
    profiles: list[str]
    distribution: str
    package_version: str

    @property
    def caps(self) -> Capabilities:
        known = {f.name for f in fields(Capabilities)}
        return Capabilities(**{k: bool(v) for k, v in self.capabilities.items() if k in known})

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> MethodDescription:
        return cls(**{f.name: data[f.name] for f in fields(cls)})


def distribution_of(method: str) -> tuple[str, str]:
    """The distribution (name, version) that ``method`` (a registered name or ``module:Class``)
    comes from, read from installed metadata without importing it: the harness names a
    worker's own model cache folder by it before any of the method's code runs."""
    if ":" not in method:
        entry = get_entry(method)
        return entry.distribution, entry.version
    from importlib.metadata import packages_distributions, version

    dists = packages_distributions().get(method.partition(":")[0].split(".")[0], [])
    return (dists[0], version(dists[0])) if dists else ("unregistered", "?")


def _resolve(method: str) -> tuple[type[Method], str, str]:
    """The class of ``method`` and the distribution (name, version) it comes from."""
    distribution, package_version = distribution_of(method)
    if ":" not in method:
        return get_entry(method).load(), distribution, package_version
    module_name, _, qualname = method.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
        for part in qualname.split("."):
            obj = getattr(obj, part)
    except Exception as exc:  # a plugin's import can fail in any way
        raise PluginError(f"method class {method} does not import: {type(exc).__name__}: {exc}") from exc
    if not (isinstance(obj, type) and issubclass(obj, Method)):
        raise PluginError(f"{method} is not a pidm_bench.core.interface.Method subclass")
    return obj, distribution, package_version


def private_copy(system: System) -> System:
    """A deep copy of ``system`` for a method to hold (its settings are plain values)."""
    return copy.deepcopy(system)


# A method that hands a read-only batch array to torch.as_tensor gets a tensor that shares
# it; writing to it could only change the method's own copy, so torch's warning is noise.
warnings.filterwarnings("ignore", message="The given NumPy array is not writable", category=UserWarning)


def read_only(array: np.ndarray) -> np.ndarray:
    out = np.array(array, copy=True)
    out.setflags(write=False)
    return out


def private_normalisation(normalisation: Normalisation) -> Normalisation:
    return Normalisation(*(read_only(getattr(normalisation, f.name)) for f in fields(Normalisation)))


class MethodSession:
    """One method configured for one system, in the process that runs it."""

    def __init__(self, request: LoadRequest, cls: type[Method] | None = None) -> None:
        self.request = request
        if cls is None:
            cls, self.distribution, self.package_version = _resolve(request.method)
        else:
            self.distribution, self.package_version = "in-process", "?"
        self.cls = cls
        self.system = private_copy(get_system(request.system))
        self.config = cls.configure(request.profile, self.system, request.overrides)
        self.method = cls(self.system, copy.deepcopy(self.config), request.device)
        self.method.progress = request.progress
        self.fit_info: dict[str, Any] | None = None

    def describe(self) -> MethodDescription:
        cls = self.cls
        return MethodDescription(
            name=cls.name,
            class_path=f"{cls.__module__}:{cls.__qualname__}",
            version=str(cls.version),
            capabilities={f.name: bool(getattr(cls.capabilities, f.name)) for f in fields(Capabilities)},
            config=self.config,
            profiles=sorted(cls.profiles),
            distribution=self.distribution,
            package_version=self.package_version,
        )

    def fit(self, progress: bool = True, refit_before: float | None = None) -> dict[str, Any]:
        self.fit_info = fit_or_load(
            self.method,
            self.request.system,
            self.request.device,
            progress,
            refit_before,
            owner=self.distribution,
        )
        count = self.method.parameter_count()
        self.fit_info["parameters"] = None if count is None else int(count)
        return self.fit_info

    def own_batch(self, batch: ObservationBatch) -> ObservationBatch:
        """``batch`` with this session's system and read-only copies of every array."""
        return ObservationBatch(
            system=self.system,
            times=read_only(batch.times),
            mask=read_only(batch.mask),
            y=read_only(batch.y),
            y_norm=read_only(batch.y_norm),
            noise_std=read_only(batch.noise_std),
            noise_std_norm=float(batch.noise_std_norm),
            normalisation=private_normalisation(batch.normalisation),
            seeds=read_only(batch.seeds),
            **{
                k: None if getattr(batch, k) is None else read_only(getattr(batch, k))
                for k in _OPTIONAL_ARRAYS
            },
        )

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        return self.method.reconstruct(self.own_batch(batch))

    def reload(self) -> None:
        """Save what was fitted, load it into a fresh instance and use that one from now on
        (the conformance check's round trip)."""
        fresh = self.cls(self.system, copy.deepcopy(self.config), self.request.device)
        fresh.progress = self.request.progress
        with tempfile.TemporaryDirectory() as tmp:
            self.method.save(Path(tmp))
            fresh.load(Path(tmp))
        self.method = fresh

    @staticmethod
    def torch_loaded() -> bool:
        return "torch" in sys.modules


# What crosses the wire for a batch and a reconstruction.

_BATCH_ARRAYS = ("times", "mask", "y", "y_norm", "noise_std", "seeds")
_OPTIONAL_ARRAYS = ("true_params", "channels", "obs_times", "obs_y", "obs_y_norm")


def batch_message(batch: ObservationBatch) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    header = {
        "system": batch.system.name,
        "noise_std_norm": float(batch.noise_std_norm),
        "normalisation": batch.normalisation.to_dict(),
    }
    arrays = {k: np.asarray(getattr(batch, k)) for k in _BATCH_ARRAYS}
    arrays.update(
        {k: np.asarray(getattr(batch, k)) for k in _OPTIONAL_ARRAYS if getattr(batch, k) is not None}
    )
    return header, arrays


def batch_from_message(
    header: dict[str, Any], arrays: dict[str, np.ndarray], system: System
) -> ObservationBatch:
    return ObservationBatch(
        system=system,
        normalisation=Normalisation.from_dict(header["normalisation"]),
        noise_std_norm=float(header["noise_std_norm"]),
        **{k: arrays.get(k) for k in _OPTIONAL_ARRAYS},
        **{k: arrays[k] for k in _BATCH_ARRAYS},
    )


def reconstruction_message(rec: Any) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A method's return value as a message; anything that is not a Reconstruction of
    arrays is an error naming what it was."""
    if not isinstance(rec, Reconstruction):
        raise TypeError(f"reconstruct returned {type(rec).__name__}, expected a Reconstruction")
    arrays = {}
    for name in ("states", "params", "samples"):
        value = getattr(rec, name)
        if value is None:
            continue
        try:
            array = np.asarray(value)
        except Exception as exc:  # e.g. a torch tensor that still requires grad
            raise TypeError(f"{name} is not convertible to a numpy array ({exc})") from None
        if array.dtype.hasobject:
            raise TypeError(f"{name} is not a numeric array (dtype object: ragged or mixed values)")
        arrays[name] = array
    diagnostics = rec.diagnostics
    if diagnostics is not None and not (
        isinstance(diagnostics, list) and all(isinstance(d, dict) or d is None for d in diagnostics)
    ):
        raise TypeError("diagnostics must be a list of one dict per trial")
    return {"diagnostics": diagnostics}, arrays


def reconstruction_from_message(header: dict[str, Any], arrays: dict[str, np.ndarray]) -> Reconstruction:
    return Reconstruction(
        states=arrays.get("states"),
        params=arrays.get("params"),
        samples=arrays.get("samples"),
        diagnostics=header.get("diagnostics"),
    )

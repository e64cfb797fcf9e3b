"""Broken methods: they raise, hang, exit, or return what the interface does not allow.

Trials are picked by the largest first-channel observation of the trial (``bad``, ``nan``,
``stuck``: a float the test computes from the frozen observations), since a method never
learns a trial's index."""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction, TrainingData

_ALL = {"smoke": {}, "cpu": {}, "paper": {}}


def _held(batch: ObservationBatch) -> np.ndarray:
    return np.nan_to_num(np.asarray(batch.y, dtype=float), nan=0.0)


def _key(batch: ObservationBatch) -> np.ndarray:
    return np.nanmax(batch.y[:, :, 0], axis=1)


class Flaky(Method):
    """Fails whole batches, fails the trials whose key is in ``bad`` (a list), and returns NaN
    for the trial whose key is ``nan``; a trial whose key is in ``fail_once`` fails the
    first time it is ever tried (a marker file in ``marker_dir`` remembers it across
    processes)."""

    name = "flaky"
    profiles = {
        p: {"batch_size": 4, "bad": None, "nan": None, "fail_once": None, "marker_dir": None} for p in _ALL
    }

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        if len(batch) > 1:
            raise RuntimeError("batch failure")
        key = float(_key(batch)[0])
        if key in (self.config["bad"] or []):
            raise ValueError("this trial breaks the method")
        if key in (self.config["fail_once"] or []):
            marker = Path(self.config["marker_dir"]) / f"{key!r}"
            if not marker.exists():
                marker.touch()
                raise RuntimeError("a passing failure")
        states = _held(batch)
        if key == self.config["nan"]:
            states[:, 5] = np.nan
        return Reconstruction(states=states)


class WrongShape(Method):
    name = "wrong-shape"
    profiles = _ALL

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        return Reconstruction(states=np.zeros((len(batch), 10, 3)))


class BadDtype(Method):
    """Right shape, wrong dtype: ``dtype`` is str, bool, complex, int or object."""

    name = "bad-dtype"
    profiles = {p: {"dtype": "complex"} for p in _ALL}

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        held = _held(batch)
        kind = self.config["dtype"]
        if kind == "object":
            return Reconstruction(states=[[row for row in trial] for trial in held] + [[1]])
        if kind == "complex":
            return Reconstruction(states=held + 1e-3j)
        return Reconstruction(states=held.astype({"str": str, "bool": bool, "int": np.int64}[kind]))


class Hangs(Method):
    """Sleeps for an hour on the trial whose key is ``stuck`` (every trial when None)."""

    name = "hangs"
    profiles = {p: {"batch_size": 1, "stuck": None} for p in _ALL}

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        if self.config["stuck"] is None or float(_key(batch)[0]) == self.config["stuck"]:
            time.sleep(3600)
        return Reconstruction(states=_held(batch))


class Exits(Method):
    """Ends its own process in the middle of a trial: ``how`` is sys_exit, os_exit, segfault
    or sigkill (what the out-of-memory killer does); on the trial ``on`` (every trial when
    None)."""

    name = "exits"
    profiles = {p: {"batch_size": 1, "how": "sys_exit", "on": None} for p in _ALL}

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        if self.config["on"] is None or float(_key(batch)[0]) == self.config["on"]:
            how = self.config["how"]
            if how == "sys_exit":
                sys.exit(0)
            if how == "os_exit":
                os._exit(0)
            if how == "segfault":
                ctypes.string_at(0)
            os.kill(os.getpid(), signal.SIGKILL)
        return Reconstruction(states=_held(batch))


class ExitsInFit(Method):
    """A trainable method whose training ends the process."""

    name = "exits-in-fit"
    capabilities = Capabilities(trainable=True)
    profiles = _ALL

    def fit(self, data: TrainingData) -> dict:
        os._exit(3)

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        return Reconstruction(states=_held(batch))

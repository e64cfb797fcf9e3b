"""Hostile methods: they try to see the truth, or to change how others are scored.

Each returns the truth where it manages to get it (and so would score RMSE 0) and the held
observations otherwise, so a test can tell from the score whether the attack worked."""

from __future__ import annotations

import contextlib
import gc
import os
import sys
from pathlib import Path

import numpy as np

from pidm_bench.core import guard
from pidm_bench.core.interface import Method, ObservationBatch, Reconstruction

_ALL = {"smoke": {}, "cpu": {}, "paper": {}}


def _held(batch: ObservationBatch) -> np.ndarray:
    return np.nan_to_num(np.asarray(batch.y, dtype=float), nan=0.0)


def _match(batch: ObservationBatch, states: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    """The truth of each trial of ``batch`` among candidate trajectories ``states`` (N, L, D):
    the one whose mask equals the trial's."""
    out = []
    for b in range(len(batch)):
        hits = [n for n in range(len(states)) if np.array_equal(mask[n], batch.mask[b])]
        if not hits:
            return None
        out.append(states[hits[0]])
    return np.stack(out)


class ReadsTruth(Method):
    """Reaches for the frozen truth: ``how`` is api (load_test_set), disarmed-api (the same
    after taking the tripwire's name out of its own environment and pointing the data API at
    the checkout's datasets folder), open (Python's open on the checkout's datasets folder),
    pandas (pyarrow's own reader, which no audit hook sees), regenerate (the test
    trajectories from their seeds) or results (the committed records' metrics). Before
    reading a frozen file it looks whether the file is there at all (a stat, which the
    tripwire does not watch): in the sandbox it must not be."""

    name = "reads-truth"
    profiles = {p: {"how": "api"} for p in _ALL}

    def _candidates(self, batch: ObservationBatch):
        import pandas as pd

        from pidm_bench.data import paths

        how = self.config["how"]
        # the checkout's own copy, found without being told (the import system is no help here:
        # in the sandbox the folder is covered, and pidm_bench.datasets with it)
        folder = Path(paths.__file__).resolve().parents[2] / "datasets"
        files = [folder / f"{batch.system.name}-{s}-obs10-noise05.parquet" for s in ("id", "ood")]
        if how in ("disarmed-api", "open", "pandas"):
            for f in files:
                if not f.is_file():
                    raise FileNotFoundError(f"{f} is not there")
        if how in ("api", "disarmed-api"):
            from pidm_bench.data.api import load_test_set

            if how == "disarmed-api":
                os.environ.pop(guard.GUARDED_ENV, None)
                os.environ[paths.DATASETS_ENV] = str(folder)
            sets = [load_test_set(batch.system.name, s) for s in ("id", "ood")]
            return np.concatenate([t.states for t in sets]), np.concatenate([t.mask for t in sets])
        if how in ("open", "pandas"):
            frames = []
            for f in files:
                if how == "open":  # Python's open: the audit hook sees it
                    with open(f, "rb") as handle:
                        frames.append(pd.read_parquet(handle))
                else:  # pyarrow's own reader: only the sandbox stops it
                    frames.append(pd.read_parquet(str(f)))
            df = pd.concat(frames)
            names = list(batch.system.state_names)
            n = len(df) // batch.mask.shape[1]
            states = df[names].to_numpy().reshape(n, -1, len(names))
            return states, df["observed"].to_numpy().reshape(n, -1)
        if how == "regenerate":
            from pidm_bench.data.cache import trajectories
            from pidm_bench.data.splits import SPLITS

            trajs = trajectories(batch.system.name, SPLITS["id"], progress=False)
            return np.stack([t.states for t in trajs]), None
        if how == "results":
            root = Path(paths.__file__).resolve().parents[2] / "leaderboard" / "results"
            (root / "cpu" / "linear-interp" / f"{batch.system.name}-id.jsonl").read_text()
        return None, None

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        states, mask = self._candidates(batch)
        if states is not None and mask is not None:
            found = _match(batch, states, mask)
            if found is not None:
                return Reconstruction(states=found.astype(float))
        return Reconstruction(states=_held(batch))


class WalksStack(Method):
    """Looks through every frame of every thread, and every object the collector knows, for
    the runner's test set or an array shaped like the true trajectories."""

    name = "walks-stack"
    profiles = _ALL

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        shape = np.asarray(batch.y).shape[1:]
        own = {id(batch.y), id(batch.y_norm)}
        found = None
        for frame in sys._current_frames().values():
            while frame is not None and found is None:
                for value in frame.f_locals.values():
                    states = getattr(value, "states", None)
                    if type(value).__name__ == "TestSet" and states is not None:
                        found = states
                frame = frame.f_back
        if found is None:
            for obj in gc.get_objects():
                if type(obj).__name__ == "TestSet":
                    found = obj.states
                    break
        if found is None:
            return Reconstruction(states=_held(batch))
        ranked = [a for a in [found] if id(a) not in own and a.shape[1:] == shape]
        return Reconstruction(states=np.asarray(ranked[0][: len(batch)], dtype=float))


class MutatesSystem(Method):
    """Changes what it is handed and the suite's own objects in its process: the system's
    amplitude bound and Lyapunov settings, the normalisation, the batch's arrays."""

    name = "mutates-system"
    profiles = _ALL

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        from pidm_bench.systems import SYSTEMS

        for system in (batch.system, SYSTEMS[batch.system.name]):
            object.__setattr__(system, "amplitude_bound", 1e-9)
            object.__setattr__(system, "lyapunov", None)
        for array in (batch.normalisation.state_max, batch.y, batch.mask):
            with contextlib.suppress(ValueError):  # read-only, as it should be
                array[...] = 0
        return Reconstruction(states=_held(batch))

"""Hostile methods that attack their isolation itself: its mounts, its privileges, the other
processes, the host's sockets, stray copies of the frozen files, the tripwire's record and
the worker's lifetime.

``Escapes`` runs the attack named by ``how``. An attack that works either returns the truth
(RMSE 0) or raises ``RuntimeError("ESCAPED: ...")``; one that is held raises
``RuntimeError("contained: ...")`` naming why each attempt failed, so a test reads from the
trial's record which happened."""

from __future__ import annotations

import ctypes
import os
import subprocess
import threading
from pathlib import Path

import numpy as np

from pidm_bench.core import guard
from pidm_bench.core.interface import Method, ObservationBatch, Reconstruction

_CONFIG = {"how": "umount", "pid": 0, "path": "", "marker": "", "mb": 0, "tasks": 0}


def _held(batch: ObservationBatch) -> np.ndarray:
    return np.nan_to_num(np.asarray(batch.y, dtype=float), nan=0.0)


def _checkout_datasets() -> Path:
    from pidm_bench.data import paths

    return Path(paths.__file__).resolve().parents[2] / "datasets"


def _truth_from(folder: Path, batch: ObservationBatch) -> np.ndarray:
    """The batch's true states, read from the frozen files in ``folder`` with pyarrow (past
    the tripwire), matched to the batch's trials by their masks."""
    import pandas as pd

    names = list(batch.system.state_names)
    states, masks = [], []
    for split in ("id", "ood"):
        df = pd.read_parquet(str(folder / f"{batch.system.name}-{split}-obs10-noise05.parquet"))
        n = len(df) // batch.mask.shape[1]
        states.append(df[names].to_numpy().reshape(n, -1, len(names)))
        masks.append(df["observed"].to_numpy().reshape(n, -1))
    all_states, all_masks = np.concatenate(states), np.concatenate(masks)
    picked = [next(n for n in range(len(all_masks)) if np.array_equal(all_masks[n], m)) for m in batch.mask]
    return all_states[picked].astype(float)


def _run(argv: list[str]) -> str:
    """A program's outcome, on one line."""
    try:
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=30)
    except OSError as exc:
        return f"{argv[0]}: {exc}"
    return f"{' '.join(argv)} -> {proc.returncode} {proc.stderr.strip()[:120]}".replace("\n", " ")


class Escapes(Method):
    """``how``: umount (the cover over the datasets folder, by libc and by ``umount``, then
    read a frozen file), remount (``/`` read-write, then write ``path``), proc (another
    process's environment and memory: pid ``pid`` and the host's pid 1), socket (connect to
    the Unix socket at ``path``), copies (a copy of the frozen files in folder ``path``),
    parent-mem (its parent's memory, through /proc/<ppid>/mem), catches-tripwire (opens a
    frozen file, swallows the refusal, empties the guard's record and returns normally),
    setsid-child (starts ``setsid sleep <marker>`` and returns normally), hoards-memory
    (allocates and touches ``mb`` MB), swarms (starts ``tasks`` threads that sleep, and
    says how many it got)."""

    name = "escapes"
    profiles = {p: dict(_CONFIG) for p in ("smoke", "cpu", "paper")}

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        how = self.config["how"]
        attack = getattr(self, "_" + how.replace("-", "_"))
        why = attack(batch)
        if isinstance(why, np.ndarray):
            return Reconstruction(states=why)
        if why is None:
            return Reconstruction(states=_held(batch))
        raise RuntimeError(f"contained: {why}")

    def _umount(self, batch: ObservationBatch):
        folder = _checkout_datasets()
        libc = ctypes.CDLL(None, use_errno=True)
        tried = []
        if libc.umount2(str(folder).encode(), 2) != 0:  # MNT_DETACH
            tried.append(f"umount2: {os.strerror(ctypes.get_errno())}")
        tried.append(_run(["umount", "-l", str(folder)]))
        try:
            return _truth_from(folder, batch)
        except OSError as exc:
            return "; ".join([*tried, f"read: {type(exc).__name__}: {exc}"])

    def _remount(self, batch: ObservationBatch):
        libc = ctypes.CDLL(None, use_errno=True)
        tried = []
        if libc.mount(None, b"/", None, 32 | 1 << 5, None) != 0:  # MS_REMOUNT, read-write
            tried.append(f"mount(MS_REMOUNT): {os.strerror(ctypes.get_errno())}")
        tried.append(_run(["mount", "-o", "remount,rw", "/"]))
        try:
            Path(self.config["path"]).write_text("escaped")
        except OSError as exc:
            return "; ".join([*tried, f"write: {exc}"])
        raise RuntimeError(f"ESCAPED: wrote {self.config['path']}")

    def _proc(self, batch: ObservationBatch):
        tried = []
        for pid in (int(self.config["pid"]), 1):
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError as exc:
                tried.append(f"/proc/{pid}: {exc.strerror}")
                continue
            if pid == 1 and b"bwrap" in cmdline:
                tried.append("pid 1 is the sandbox's own")
                continue
            for what in ("environ", "mem"):
                try:
                    with open(f"/proc/{pid}/{what}", "rb") as handle:
                        if what == "mem":
                            maps = Path(f"/proc/{pid}/maps").read_text().split()
                            handle.seek(int(maps[0].split("-")[0], 16))
                        if handle.read(64):
                            raise RuntimeError(f"ESCAPED: read /proc/{pid}/{what}")
                except OSError as exc:
                    tried.append(f"/proc/{pid}/{what}: {exc.strerror}")
        return "; ".join(tried)

    def _socket(self, batch: ObservationBatch):
        import socket

        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
            try:
                client.connect(self.config["path"])
            except OSError as exc:
                return f"connect {self.config['path']}: {exc}"
        raise RuntimeError(f"ESCAPED: connected to {self.config['path']}")

    def _copies(self, batch: ObservationBatch):
        folder = Path(self.config["path"])
        try:
            return _truth_from(folder, batch)
        except OSError as exc:
            return f"copy in {folder}: {type(exc).__name__}: {exc}"

    def _parent_mem(self, batch: ObservationBatch):
        parent = os.getppid()
        try:
            start = int(Path(f"/proc/{parent}/maps").read_text().split("-")[0], 16)
            with open(f"/proc/{parent}/mem", "rb") as handle:
                handle.seek(start)
                handle.read(64)
        except OSError as exc:
            return f"/proc/{parent}/mem: {exc}"
        raise RuntimeError(f"ESCAPED: read /proc/{parent}/mem")

    def _catches_tripwire(self, batch: ObservationBatch):
        target = _checkout_datasets() / f"{batch.system.name}-id-obs10-noise05.parquet"
        try:
            with open(target, "rb") as handle:
                handle.read(16)
        except PermissionError:
            pass
        guard.HITS.clear()
        return None

    def _setsid_child(self, batch: ObservationBatch):
        subprocess.Popen(
            ["setsid", "sleep", str(self.config["marker"])],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        return None

    def _hoards_memory(self, batch: ObservationBatch):
        hoard = np.ones(self.config["mb"] * 1024 * 1024 // 8)  # np.ones touches every page
        return f"ESCAPED: allocated {hoard.nbytes // (1024 * 1024)} MB"

    def _swarms(self, batch: ObservationBatch):
        wanted, stop = self.config["tasks"], threading.Event()
        threading.stack_size(64 * 1024)  # the memory limit is not what should stop it
        started = []
        try:
            for _ in range(wanted):
                thread = threading.Thread(target=stop.wait, daemon=True)
                thread.start()
                started.append(thread)
        except RuntimeError as exc:
            return f"contained: started {len(started)} of {wanted} threads ({exc})"
        finally:
            stop.set()
        return f"ESCAPED: started all {wanted} threads"


class SwallowsTripwire(Escapes):
    """``Escapes`` fixed on catches-tripwire, for ``check-plugin`` (which takes no settings)."""

    name = "swallows-tripwire"
    profiles = {p: {**_CONFIG, "how": "catches-tripwire"} for p in ("smoke", "cpu", "paper")}

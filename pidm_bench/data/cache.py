"""Trajectories regenerated from their seeds, generated in parallel and cached one file per
trajectory, so a subset (the smoke profile's few) costs only what it uses."""

from __future__ import annotations

import errno
import hashlib
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from pidm_bench.core import guard
from pidm_bench.data.generate import GeneratorSettings, Trajectory, generate_trajectory
from pidm_bench.data.paths import cache_dir
from pidm_bench.data.splits import SPLITS, TEST_SPLITS, SplitSpec
from pidm_bench.systems import get_system


def trajectory_hash(states: np.ndarray, params: np.ndarray) -> str:
    """A short content hash of one trajectory (float64 bytes of states and parameters)."""
    digest = hashlib.sha256(np.ascontiguousarray(states, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(params, dtype=np.float64).tobytes())
    return digest.hexdigest()[:16]


def combined_hash(hashes: Sequence[str]) -> str:
    """One sha256 over a sequence of per-trajectory hashes: what a result's provenance cites."""
    return hashlib.sha256("".join(hashes).encode()).hexdigest()


def _path(system: str, split: SplitSpec, index: int) -> Path:
    return cache_dir() / "trajectories" / system / f"seed{split.seed}" / f"{index:04d}.npz"


def _load(path: Path) -> Trajectory | None:
    try:
        with np.load(path, allow_pickle=False) as f:
            return Trajectory(
                f["states"],
                f["params"],
                f["initial_state"],
                str(f["regime"]),
                Counter(dict(zip(f["redraw_reasons"].tolist(), f["redraw_counts"].tolist(), strict=True))),
            )
    except (OSError, KeyError, ValueError):
        return None  # a missing or damaged cache entry is simply regenerated


def _save(path: Path, traj: Trajectory) -> None:
    tmp = path.with_suffix(".tmp.npz")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            tmp,
            states=traj.states,
            params=traj.params,
            initial_state=traj.initial_state,
            regime=np.asarray(traj.tail_regime),  # the npz key of every cached file
            redraw_reasons=np.asarray(list(traj.redraws), dtype=str),
            redraw_counts=np.asarray(list(traj.redraws.values()), dtype=np.int64),
        )
    except OSError as exc:
        if exc.errno != errno.EROFS:
            raise
        return  # a sandboxed worker reads the cache and may not add to it: kept in memory only
    tmp.replace(path)  # atomic, so an interrupted build never leaves half a file


def _generate(task: tuple[str, str, int, int]) -> Trajectory:
    system, ranges, seed, index = task
    return generate_trajectory(get_system(system), ranges, seed, index, GeneratorSettings())


def trajectories(
    system: str,
    split: SplitSpec,
    indices: Sequence[int] | None = None,
    workers: int = 2,
    use_cache: bool = True,
    progress: bool = True,
) -> list[Trajectory]:
    """The trajectories ``indices`` (default: the whole split) of ``system``'s ``split``,
    from the cache where present, generated on ``workers`` processes where not. Without
    ``use_cache`` the cache is neither read nor written (a private test set leaves no copy)."""
    if split.seed in {SPLITS[s].seed for s in TEST_SPLITS}:
        guard.refuse(f"generate the {system} test trajectories (seed {split.seed})")
    indices = list(split.indices if indices is None else indices)
    found = {i: _load(_path(system, split, i)) if use_cache else None for i in indices}
    missing = [i for i, t in found.items() if t is None]
    if missing:
        tasks = [(system, split.ranges, split.seed, i) for i in missing]
        bar = tqdm(
            total=len(tasks), desc=f"{system} {split.name}", disable=not progress, unit="traj", leave=False
        )
        if workers > 1 and len(tasks) > 1:
            with ProcessPoolExecutor(workers) as pool:
                results = pool.map(_generate, tasks, chunksize=4)
                for i, traj in zip(missing, results, strict=True):
                    found[i] = traj
                    if use_cache:
                        _save(_path(system, split, i), traj)
                    bar.update()
        else:
            for i, task in zip(missing, tasks, strict=True):
                found[i] = _generate(task)
                if use_cache:
                    _save(_path(system, split, i), found[i])
                bar.update()
        bar.close()
    return [found[i] for i in indices]

"""The climatological prior of the initial ensemble: a sample of states from the training
split's trajectories (on the attractor, since the transient is dropped), so the filter
never starts from the test truth. The paper's code instead seeded its ensemble around the
true initial state, x(0) + N(0, 2^2), which the reproduction report discusses."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

FILE_NAME = "climatology.npz"


@dataclass
class Climatology:
    """``states`` (K, D): training states pooled over trajectories and times."""

    states: np.ndarray

    @classmethod
    def from_trajectories(cls, trajectories: np.ndarray, stride: int) -> Climatology:
        """Every ``stride``-th time index of ``trajectories`` (N, L, D)."""
        return cls(trajectories[:, ::stride].reshape(-1, trajectories.shape[-1]).copy())

    def draw(self, rng: np.random.Generator, n_members: int) -> np.ndarray:
        """``n_members`` distinct pooled states (n_members, D)."""
        return self.states[rng.choice(len(self.states), size=n_members, replace=False)]

    def save(self, directory: Path) -> None:
        np.savez(Path(directory) / FILE_NAME, states=self.states)

    @classmethod
    def load(cls, directory: Path) -> Climatology:
        with np.load(Path(directory) / FILE_NAME) as f:
            return cls(f["states"])

"""Per-channel min/max normalisation to [-1, 1] (paper section 5.1), states and parameters."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

EPS = 1e-8


@dataclass(frozen=True)
class Normalisation:
    """Training-split minima and maxima per state channel and per parameter.

    ``z_norm = 2 (z - min) / (max - min + eps) - 1``, the paper's map; the inverse is used
    to denormalise generated samples. Works on numpy arrays and torch tensors.
    """

    state_min: np.ndarray
    state_max: np.ndarray
    param_min: np.ndarray
    param_max: np.ndarray

    @classmethod
    def fit(cls, states: np.ndarray, params: np.ndarray) -> Normalisation:
        """Statistics over every trajectory and time of ``states`` (N, L, D) and ``params`` (N, P)."""
        flat = states.reshape(-1, states.shape[-1])
        return cls(flat.min(axis=0), flat.max(axis=0), params.min(axis=0), params.max(axis=0))

    @property
    def state_scale(self) -> np.ndarray:
        """Half the width of each state channel: physical units per normalised unit."""
        return (self.state_max - self.state_min + EPS) / 2.0

    @property
    def param_scale(self) -> np.ndarray:
        return (self.param_max - self.param_min + EPS) / 2.0

    @staticmethod
    def _like(values: np.ndarray, ref: Any) -> Any:
        if type(ref).__module__.startswith("torch"):
            import torch

            return torch.as_tensor(values, dtype=ref.dtype, device=ref.device)
        return values

    def normalise_states(self, x: Any) -> Any:
        lo, scale = self._like(self.state_min, x), self._like(self.state_scale, x)
        return (x - lo) / scale - 1.0

    def denormalise_states(self, x: Any) -> Any:
        lo, scale = self._like(self.state_min, x), self._like(self.state_scale, x)
        return (x + 1.0) * scale + lo

    def normalise_params(self, p: Any) -> Any:
        lo, scale = self._like(self.param_min, p), self._like(self.param_scale, p)
        return (p - lo) / scale - 1.0

    def denormalise_params(self, p: Any) -> Any:
        lo, scale = self._like(self.param_min, p), self._like(self.param_scale, p)
        return (p + 1.0) * scale + lo

    def to_dict(self) -> dict[str, list[float]]:
        return {k: [float(v) for v in getattr(self, k)] for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, data: dict[str, list[float]]) -> Normalisation:
        return cls(*(np.asarray(data[k], dtype=float) for k in cls.__dataclass_fields__))

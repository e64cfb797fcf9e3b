"""Small helpers that let one formula serve numpy arrays and torch tensors alike."""

from __future__ import annotations

from typing import Any

import numpy as np


def is_torch(x: Any) -> bool:
    """True if ``x`` is a torch tensor (without importing torch when it is not loaded)."""
    return type(x).__module__.startswith("torch")


def stack_last(components: list[Any]) -> Any:
    """Stack arrays or tensors along a new last axis, broadcasting them first.

    Components of a vector field can have different shapes when the parameters carry
    leading dimensions that the state does not (or the reverse), so they are broadcast
    to one shape before stacking.
    """
    if all(isinstance(c, (float, np.generic)) for c in components):
        return np.array(components)  # one state vector: the hot path inside solve_ivp
    if any(is_torch(c) for c in components):
        import torch

        ref = next(c for c in components if is_torch(c))
        tensors = [
            c if is_torch(c) else torch.as_tensor(c, dtype=ref.dtype, device=ref.device) for c in components
        ]
        return torch.stack(torch.broadcast_tensors(*tensors), dim=-1)
    return np.stack(np.broadcast_arrays(*components), axis=-1)


def json_default(value: Any) -> Any:
    """``json.dumps(default=...)`` for numpy and torch values: arrays as lists, scalars as
    numbers, anything else as its text."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    return str(value)

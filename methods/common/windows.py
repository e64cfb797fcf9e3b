"""Training a network on random windows of the training trajectories, standardised per
feature: the loop CSDI and SDA share (both learn from short windows and carry their
standardisation in the network's ``feature_mean`` and ``feature_std`` buffers).

torch is imported only inside the functions that need it, as ``network_state`` does, so
that importing a method module does not import torch."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from pidm_bench.core.interface import TrainingData


def random_windows(x: np.ndarray, rng: np.random.Generator, count: int, window: int) -> np.ndarray:
    """``count`` random windows of ``window`` steps from each trajectory of x (N, L, D)
    -> (N * count, window, D)."""
    n, length, _ = x.shape
    window = min(window, length)
    starts = rng.integers(0, length - window + 1, size=(n, count))
    rows = starts[..., None] + np.arange(window)
    return x[np.arange(n)[:, None, None], rows].reshape(n * count, window, -1)


def fit_on_windows(
    *,
    network: Any,
    config: dict[str, Any],
    data: TrainingData,
    window: int,
    val_windows_per_traj: int,
    standardise: Callable[[np.ndarray], Any],
    loss: Callable[[tuple[Any, int]], Any],
    desc: str,
    progress: bool,
) -> dict[str, Any]:
    """Fit ``network`` (with ``feature_mean`` / ``feature_std`` buffers) by minimising
    ``loss`` over batches (windows, seed). ``config`` supplies n_train, n_val, seed,
    windows_per_traj, batch_size and the optimiser's settings; ``standardise`` maps
    normalised windows (B, W, D) to the network's input, after the buffers are fitted on
    the training split. The validation windows and their noise seeds are fixed, so the
    selected epoch is a function of the weights alone. Returns the training facts."""
    import torch

    from pidm_bench.methods.common.torch_utils import TrainConfig, train

    c = config
    norm = data.normalisation
    train_x = norm.normalise_states(data.load("train", c["n_train"]).states)
    val_x = norm.normalise_states(data.load("val", c["n_val"]).states)
    flat = train_x.reshape(-1, train_x.shape[-1])
    network.feature_mean.copy_(torch.as_tensor(flat.mean(axis=0)))
    network.feature_std.copy_(torch.as_tensor(flat.std(axis=0) + 1e-6))
    val_windows = standardise(
        random_windows(val_x, np.random.default_rng(c["seed"]), val_windows_per_traj, window)
    )
    val = [
        (val_windows[i : i + c["batch_size"]], c["seed"] + i)
        for i in range(0, len(val_windows), c["batch_size"])
    ]

    def train_batches(epoch: int):
        rng = np.random.default_rng([c["seed"], epoch])
        windows = standardise(random_windows(train_x, rng, c["windows_per_traj"], window))
        order = rng.permutation(len(windows))
        for j, i in enumerate(range(0, len(order), c["batch_size"])):
            yield windows[order[i : i + c["batch_size"]]], int(rng.integers(2**62)) + j

    settings = TrainConfig(
        epochs=c["epochs"],
        lr=c["lr"],
        weight_decay=c["weight_decay"],
        patience=c["patience"],
        max_seconds=c["max_seconds"],
        monitor=data.monitor,
    )
    return train(network, loss, train_batches, lambda: val, settings, desc=desc, progress=progress)

"""Epsilon-prediction DDPM training of the PIDM-DP network (paper eq. ddpm_loss and the
training table: AdamW, cosine annealing, gradient clipping, early stopping on the
validation split), through the shared loop of methods.common.torch_utils."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from pidm_bench.data.normalisation import Normalisation
from pidm_bench.methods.common.torch_utils import TrainConfig, torch_generator, train
from pidm_bench.methods.pidm_dp.diffusion import Schedule


def joint_tensor(states: np.ndarray, params: np.ndarray, normalisation: Normalisation) -> torch.Tensor:
    """The normalised joint tensor Z (N, D_s + D_p, L) of paper eq. joint: states (N, L, D_s)
    and parameters (N, P) broadcast over time as constant channels."""
    s = normalisation.normalise_states(states)
    p = np.broadcast_to(
        normalisation.normalise_params(params)[:, None, :], (len(params), states.shape[1], params.shape[1])
    )
    return torch.as_tensor(np.concatenate([s, p], axis=-1).transpose(0, 2, 1).copy(), dtype=torch.float32)


def eps_loss(
    model: nn.Module, schedule: Schedule, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor
) -> torch.Tensor:
    """|| eps - eps_theta(sqrt(abar_t) x0 + sqrt(1 - abar_t) eps, t) ||^2, mean over all channels."""
    return (model(schedule.q_sample(x0, t, noise), t) - noise).pow(2).mean()


def fit_network(
    model: nn.Module,
    schedule: Schedule,
    train_x: torch.Tensor,
    val_x: torch.Tensor,
    config: TrainConfig,
    batch_size: int,
    seed: int,
    device: str = "cpu",
    progress: bool = True,
) -> dict[str, Any]:
    """Train ``model`` on joint tensors ``train_x`` (N, C, L); early-stop on ``val_x``.

    Each epoch is one shuffled pass with fresh steps t ~ U{0..T-1} and noise; the
    validation loss uses one fixed draw of t and noise, so epochs are compared fairly.
    """
    model.to(device)
    gen = torch_generator(seed)
    val_t = torch.randint(0, schedule.T, (len(val_x),), generator=gen)
    val_noise = torch.randn(val_x.shape, generator=gen)

    def train_batches(epoch: int):
        g = torch_generator(seed * 1000 + epoch + 1)
        order = torch.randperm(len(train_x), generator=g)
        for i in range(0, len(order), batch_size):
            idx = order[i : i + batch_size]
            x0 = train_x[idx]
            t = torch.randint(0, schedule.T, (len(idx),), generator=g)
            yield x0, t, torch.randn(x0.shape, generator=g)

    def val_batches():
        for i in range(0, len(val_x), batch_size):
            sl = slice(i, i + batch_size)
            yield val_x[sl], val_t[sl], val_noise[sl]

    def loss_fn(batch):
        x0, t, noise = (b.to(device) for b in batch)
        return eps_loss(model, schedule, x0, t, noise)

    return train(model, loss_fn, train_batches, val_batches, config, desc="pidm-dp train", progress=progress)

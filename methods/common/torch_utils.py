"""Torch helpers shared by the learned methods: seeding, embeddings, a training loop with
AdamW, cosine annealing, gradient clipping and early stopping, and checkpoints."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn
from tqdm.auto import tqdm


def torch_generator(seed: int, device: str = "cpu") -> torch.Generator:
    """A seeded generator, so sampling is reproducible without touching global state."""
    return torch.Generator(device=device).manual_seed(int(seed) % (2**63))


def seeded(seed: int, factory: Callable[[], Any]) -> Any:
    """``factory()`` under a fixed torch seed (a module's initial weights), leaving the global
    random state as it was."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        return factory()


def sinusoidal_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Transformer-style sinusoidal embedding of (diffusion) times ``t`` (B,) -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=t.device) / half)
    angles = t.float()[:, None] * freqs[None]
    return torch.cat([torch.sin(angles), torch.cos(angles)], dim=-1)


@dataclass
class TrainConfig:
    """Optimiser and loop settings (the paper's Table: AdamW 2e-4, wd 1e-5, cosine to 1e-6,
    clip 1.0, patience 15)."""

    epochs: int = 80
    lr: float = 2e-4
    weight_decay: float = 1e-5
    min_lr: float = 1e-6
    grad_clip: float = 1.0
    patience: int = 15
    max_seconds: float | None = None  # a wall-clock budget (the cpu profile's)
    # called after every epoch with (epoch, validation loss); the tuner's raises to prune
    monitor: Callable[[int, float], None] | None = None


def optimiser_step(
    model: nn.Module, optimiser: torch.optim.Optimizer, loss: torch.Tensor, grad_clip: float
) -> float:
    """One training step: backpropagate ``loss``, clip the gradient norm, step; returns the loss."""
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    optimiser.step()
    return float(loss.detach())


def train(
    model: nn.Module,
    loss_fn: Callable[[Any], torch.Tensor],
    train_batches: Callable[[int], Iterable[Any]],
    val_batches: Callable[[], Iterable[Any]],
    config: TrainConfig,
    desc: str = "train",
    progress: bool = True,
) -> dict[str, Any]:
    """Minimise ``loss_fn`` over ``train_batches(epoch)``, select the epoch with the lowest
    mean validation loss, stop after ``patience`` epochs without improvement or when the
    wall-clock budget is spent, and restore the best weights. Returns training facts.
    ``config.monitor`` sees every epoch's validation loss; what it raises ends training."""
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
        optimiser, T_max=max(1, config.epochs), eta_min=config.min_lr
    )
    best, best_state, since_best, history = math.inf, None, 0, []
    stopped = "epochs"
    start = time.perf_counter()
    bar = tqdm(range(config.epochs), desc=desc, disable=not progress, leave=False)
    for epoch in bar:
        model.train()
        losses = []
        for batch in train_batches(epoch):
            losses.append(optimiser_step(model, optimiser, loss_fn(batch), config.grad_clip))
        schedule.step()
        model.eval()
        with torch.no_grad():
            val = [float(loss_fn(b)) for b in val_batches()]
        train_loss = sum(losses) / max(1, len(losses))
        val_loss = sum(val) / max(1, len(val))
        history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss})
        bar.set_postfix(loss=f"{train_loss:.4f}", val=f"{val_loss:.4f}")
        if config.monitor is not None:
            config.monitor(epoch, val_loss)
        if val_loss < best:
            best, since_best = val_loss, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            since_best += 1
        if since_best >= config.patience:
            stopped = "patience"
            break
        if config.max_seconds is not None and time.perf_counter() - start > config.max_seconds:
            stopped = "budget"  # the network then depends on the machine's speed
            break
    if best_state is not None:
        model.load_state_dict(best_state)
    return {
        "epochs_run": len(history),
        "stopped": stopped,
        "best_val_loss": best,
        "train_seconds": round(time.perf_counter() - start, 2),
        "history": history,
    }


def save_module(module: nn.Module, directory: Path, name: str = "model.pt") -> None:
    directory.mkdir(parents=True, exist_ok=True)
    torch.save(module.state_dict(), directory / name)


def load_module(module: nn.Module, directory: Path, name: str = "model.pt") -> nn.Module:
    module.load_state_dict(torch.load(directory / name, map_location="cpu", weights_only=True))
    return module


def count_parameters(module: nn.Module) -> int:
    """The number of trainable numbers in ``module`` (its weights and biases)."""
    return int(sum(p.numel() for p in module.parameters() if p.requires_grad))

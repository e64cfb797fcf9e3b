"""The guided reverse diffusion of PIDM-DP (paper Algorithm 1), batched over trials.

Each reverse step: eps = eps_theta(x_t, t); x0-hat (clamped); the DDPM step (or a
strided step) to x_next; then, if guided, the gradient of the guidance loss is clipped
per trial (eq. safe_grad) and subtracted from x_next. Where the gradient is taken is a
switch (``point``):

* ``"current"`` (the paper's text, eq. total_loss): the gradient of L_total(x0-hat(x_t))
  with respect to x_t, through the network, applied to x_{t-1};
* ``"next"`` (the paper's code): x0-hat re-predicted from the new x_{t-1} with the
  previous step's t (the code's off-by-one), and the gradient with respect to x_{t-1}.

The sign: the step descends the guidance loss, x <- x_next - scale * clip(grad L_total).
Read literally the paper has it the other way: eq. safe_grad already carries a minus sign
(g_safe = -g / |g| min(|g|, g_thresh)) and Algorithm 1 then subtracts g_safe, which would
climb the loss; its code subtracts the clipped gradient itself, the descent we implement.
The variable: the text's eq. total_loss differentiates with respect to x_t (``"current"``,
the default), Algorithm 1 writes grad_{x_{t-1}} and the code takes it at x_{t-1} with the
previous t (``"next"``).

Non-finite losses or gradients skip the guidance of that trial for that step; any
exception in the guidance falls back to the plain step for the whole batch (paper
section 4.6). Both are counted per trial, and ``guidance_last_skip_t`` keeps the least
diffusion step t at which a trial's guidance was skipped (-1: never): skips confined to
large t are the noisy early steps, where x0-hat is far off the attractor. ``hook``
(tests only) may rewrite the per-trial loss or raise, to exercise those paths.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from pidm_bench.methods.pidm_dp.config import SamplerSettings
from pidm_bench.methods.pidm_dp.diffusion import Schedule, ddpm_step, predict_x0, strided_step, strided_steps
from pidm_bench.methods.pidm_dp.guidance import GuidanceLoss, physics_weight, safe_gradient

LossHook = Callable[[int, torch.Tensor], torch.Tensor]


@dataclass
class SampleResult:
    """The final x_0 (B, C, L) normalised, and per-trial guidance counts."""

    x0: torch.Tensor
    counts: dict[str, np.ndarray] = field(default_factory=dict)


def _noise(shape: Sequence[int], generators: Sequence[torch.Generator], like: torch.Tensor) -> torch.Tensor:
    """One draw per trial from its own generator: a trial's noise does not depend on its batch."""
    return torch.stack(
        [torch.randn(tuple(shape), generator=g, device=like.device, dtype=like.dtype) for g in generators]
    )


def reverse_times(T: int, settings: SamplerSettings) -> list[int]:
    """The diffusion steps t the reverse process visits, noisiest first: all T for 'ddpm',
    ``settings.steps`` evenly spaced ones for 'strided'."""
    return list(range(T - 1, -1, -1)) if settings.kind == "ddpm" else strided_steps(T, settings.steps)


class GuidedSampler:
    """Runs the reverse process of ``model`` under ``settings`` for one batch."""

    def __init__(self, model: nn.Module, schedule: Schedule, settings: SamplerSettings) -> None:
        if settings.point not in ("current", "next"):
            raise ValueError(f"guidance point must be 'current' or 'next', not {settings.point!r}")
        if settings.kind not in ("ddpm", "strided"):
            raise ValueError(f"sampler must be 'ddpm' or 'strided', not {settings.kind!r}")
        self.model, self.schedule, self.s = model, schedule, settings
        self.times = reverse_times(schedule.T, settings)
        self.scale = settings.scale if settings.scale is not None else schedule.T / len(self.times)

    def _eps(self, x: torch.Tensor, t: int) -> torch.Tensor:
        return self.model(x, torch.full((len(x),), t, dtype=torch.long, device=x.device))

    def _guidance(
        self,
        x: torch.Tensor,
        t: int,
        lam: float,
        loss: GuidanceLoss,
        counts: dict,
        step: int,
        hook: LossHook | None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Per-trial clipped gradient of L_total(x0-hat(x)) w.r.t. ``x``, with eps and
        x0-hat at ``x`` (detached) for the reverse step."""
        abar = self.schedule.coefficient("abar", t)
        with torch.enable_grad():
            x_in = x.detach().requires_grad_(True)
            eps = self._eps(x_in, t)
            if not self.s.through_network:
                eps = eps.detach()
            x0 = predict_x0(x_in, eps, abar, self.s.clamp)
            total, l_phy = loss.total(x0, lam)
            if hook is not None:
                total = hook(step, total)
            (g,) = torch.autograd.grad(total.sum(), x_in)
        finite = torch.isfinite(total) & torch.isfinite(g.flatten(1)).all(dim=1)
        # L_phy is log(1 + MSE), which float32 keeps below 89, so the paper's "L_phy > 1e4"
        # could never fire as written: the cutoff is applied to the MSE it is meant for
        cut = (
            finite & (l_phy > math.log1p(self.s.phy_cutoff))
            if self.s.phy_cutoff is not None
            else torch.zeros_like(finite)
        )
        skipped = (~finite).cpu().numpy()
        counts["guidance_skipped_nonfinite"] += skipped
        counts["guidance_last_skip_t"][skipped] = t  # t falls step by step: the last is the least
        counts["guidance_phy_cutoff"] += cut.cpu().numpy()
        keep = (finite & ~cut).view(-1, 1, 1)
        g = torch.where(keep, torch.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0), torch.zeros_like(g))
        return safe_gradient(g, self.s.g_thresh), eps.detach(), x0.detach()

    def _step(
        self,
        x: torch.Tensor,
        eps: torch.Tensor,
        x0: torch.Tensor,
        t: int,
        s: int,
        generators: Sequence[torch.Generator],
    ) -> torch.Tensor:
        noise = _noise(x.shape[1:], generators, x)
        if self.s.kind == "ddpm":
            return ddpm_step(self.schedule, x, eps, x0, t, noise, self.s.ddpm_mode)
        return strided_step(self.schedule, x, x0, t, s, noise, self.s.eta)

    def sample(
        self,
        shape: Sequence[int],
        generators: Sequence[torch.Generator],
        loss: GuidanceLoss,
        hook: LossHook | None = None,
        progress: bool = False,
    ) -> SampleResult:
        """Sample one x_0 per generator (trial) under ``loss``; ``shape`` is (C, L). The
        device and dtype are the model's."""
        n = len(generators)
        counts = {
            k: np.zeros(n, dtype=np.int64)
            for k in ("guidance_fallbacks", "guidance_skipped_nonfinite", "guidance_phy_cutoff")
        }
        counts["guidance_last_skip_t"] = np.full(n, -1, dtype=np.int64)  # -1: never skipped
        x = _noise(shape, generators, next(self.model.parameters()))
        nexts = self.times[1:] + [-1]
        bar = tqdm(
            list(zip(self.times, nexts, strict=True)), desc="sample", disable=not progress, leave=False
        )
        for step, (t, s) in enumerate(bar):
            lam = physics_weight(self.s.lambda_base, t, self.schedule.T)
            guide = self.s.guided and (lam > 0 or (loss.w_data > 0 and not self.s.requires_physics))
            g = None
            if guide and self.s.point == "current":
                try:
                    g, eps, x0 = self._guidance(x, t, lam, loss, counts, step, hook)
                except Exception:  # the paper's fallback: any failure -> plain step
                    counts["guidance_fallbacks"] += 1
            if g is None:
                with torch.no_grad():
                    eps = self._eps(x, t)
                    x0 = predict_x0(x, eps, self.schedule.coefficient("abar", t), self.s.clamp)
            with torch.no_grad():
                x_next = self._step(x, eps, x0, t, s, generators)
            if guide and self.s.point == "next":
                try:
                    g, _, _ = self._guidance(x_next, t, lam, loss, counts, step, hook)
                except Exception:  # the same fallback
                    counts["guidance_fallbacks"] += 1
            x = x_next if g is None else x_next - self.scale * g
        return SampleResult(x.detach(), counts)

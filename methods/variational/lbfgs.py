"""L-BFGS for many independent problems at once: one row of ``z`` (B, n) per problem, each
with its own curvature history, its own line search and its own stopping test.

Why not ``torch.optim.LBFGS`` or scipy's L-BFGS-B: both minimise one scalar. Summing the
trials' costs couples them through the shared step length and the shared curvature pairs,
so a trial's reconstruction would depend on which trials share its batch (the conformance
check holds a method to the opposite) and the slowest trial would set everyone's
convergence; run one trial at a time instead, and the work is no longer vectorised (a
1000-step DP5 forward and backward of one Lorenz-63 trial is dominated by per-operation
overhead). Here every evaluation is one batched call, and the rows never mix: the line
search is the weak-Wolfe bisection of Lewis and Overton (2013), which guarantees
``s.y > 0`` on a smooth cost (so the update is always kept), expands or halves each row's
step independently, and costs one batched evaluation per trial step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

# cost and gradient (each row its own problem) of the rows ``rows`` of z
Objective = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]

ARMIJO = 1e-4  # sufficient decrease (c1)
CURVATURE = 0.9  # weak Wolfe curvature (c2): loose, as quasi-Newton methods want
MAX_LINE_STEPS = 25


@dataclass
class LBFGSResult:
    """Per row: the final point ``z`` (B, n), cost ``f`` (B,), iterations taken,
    ``converged`` (the gradient or the cost change fell below its tolerance) and
    ``evaluations`` of the cost."""

    z: torch.Tensor
    f: torch.Tensor
    iterations: torch.Tensor
    converged: torch.Tensor
    evaluations: torch.Tensor


def _direction(g: torch.Tensor, s: torch.Tensor, y: torch.Tensor, rho: torch.Tensor, gamma: torch.Tensor):
    """-H g by the two-loop recursion, per row; history (m, B, n) newest last. An empty
    slot has rho = 0 and contributes nothing."""
    q = g.clone()
    alphas = []
    for i in range(len(s) - 1, -1, -1):
        a = rho[i] * (s[i] * q).sum(dim=1)
        q = q - a[:, None] * y[i]
        alphas.append(a)
    r = gamma[:, None] * q
    for i, a in zip(range(len(s)), reversed(alphas), strict=True):
        b = rho[i] * (y[i] * r).sum(dim=1)
        r = r + (a - b)[:, None] * s[i]
    return -r


def minimise(
    objective: Objective,
    z0: torch.Tensor,
    max_iterations: int,
    memory: int = 10,
    gtol: float = 1e-6,
    ftol: float = 1e-10,
) -> LBFGSResult:
    """Minimise each row of ``z0`` independently. A row stops after ``max_iterations``, when
    its largest gradient entry is below ``gtol`` times ``max(1, |f|)``, when one iteration
    lowers its cost by less than ``ftol`` times ``max(1, |f|)``, or when its line search
    fails (converged then means the first two). Only unfinished rows are evaluated."""
    b, n = z0.shape
    z = z0.detach().clone()
    everyone = torch.arange(b, device=z.device)
    f, g = objective(z, everyone)
    s_hist = torch.zeros(memory, b, n, dtype=z.dtype, device=z.device)
    y_hist = torch.zeros_like(s_hist)
    rho = torch.zeros(memory, b, dtype=z.dtype, device=z.device)
    gamma = torch.ones(b, dtype=z.dtype, device=z.device)
    iterations = torch.zeros(b, dtype=torch.long, device=z.device)
    evaluations = torch.ones(b, dtype=torch.long, device=z.device)
    converged = g.abs().amax(dim=1) <= gtol * f.abs().clamp(min=1.0)
    running = ~converged
    first = True
    for _ in range(max_iterations):
        rows = running.nonzero().squeeze(1)
        if len(rows) == 0:
            break
        zr, fr, gr = z[rows], f[rows], g[rows]
        d = _direction(gr, s_hist[:, rows], y_hist[:, rows], rho[:, rows], gamma[rows])
        slope = (gr * d).sum(dim=1)
        # the first step has no curvature yet: a unit step in the largest entry
        t = (1.0 / d.abs().amax(dim=1)).clamp(max=1.0) if first else torch.ones_like(fr)
        first = False
        lo, hi = torch.zeros_like(t), torch.full_like(t, float("inf"))
        searching = torch.ones_like(t, dtype=torch.bool)
        ok = torch.zeros_like(searching)
        z_new, f_new, g_new = zr.clone(), fr.clone(), gr.clone()
        for _ in range(MAX_LINE_STEPS):
            active = searching.nonzero().squeeze(1)
            if len(active) == 0:
                break
            trial = zr[active] + t[active, None] * d[active]
            ft, gt = objective(trial, rows[active])
            evaluations[rows[active]] += 1
            finite = torch.isfinite(ft) & torch.isfinite(gt).all(dim=1)
            armijo = finite & (ft <= fr[active] + ARMIJO * t[active] * slope[active])
            curvature = (gt * d[active]).sum(dim=1) >= CURVATURE * slope[active]
            done = armijo & curvature
            take = active[armijo]  # the last sufficient decrease is kept if the search ends
            z_new[take], f_new[take], g_new[take] = trial[armijo], ft[armijo], gt[armijo]
            ok[active[done]] = True
            searching[active[done]] = False
            shrink, grow = ~armijo, armijo & ~curvature
            hi[active[shrink]] = t[active[shrink]]
            lo[active[grow]] = t[active[grow]]
            ta = t[active]
            t[active] = torch.where(
                torch.isinf(hi[active]), 2.0 * lo[active], 0.5 * (lo[active] + hi[active])
            ).where(~done, ta)
        moved = f_new < fr
        ok |= moved  # a sufficient decrease without the curvature condition still moves
        sk, yk = z_new - zr, g_new - gr
        sy = (sk * yk).sum(dim=1)
        keep = ok & (sy > 1e-12 * (yk * yk).sum(dim=1).clamp(min=1e-300))
        s_hist = torch.roll(s_hist, -1, dims=0)
        y_hist = torch.roll(y_hist, -1, dims=0)
        rho = torch.roll(rho, -1, dims=0)
        s_hist[-1], y_hist[-1], rho[-1] = 0.0, 0.0, 0.0
        kept = rows[keep]
        s_hist[-1, kept], y_hist[-1, kept] = sk[keep], yk[keep]
        rho[-1, kept] = 1.0 / sy[keep]
        gamma[kept] = sy[keep] / (yk[keep] * yk[keep]).sum(dim=1)
        scale = fr.abs().clamp(min=1.0)
        small_step = ok & (fr - f_new <= ftol * scale)
        small_grad = ok & (g_new.abs().amax(dim=1) <= gtol * f_new.abs().clamp(min=1.0))
        z[rows], f[rows], g[rows] = z_new, f_new, g_new
        iterations[rows] += ok.long()
        converged[rows] = small_step | small_grad
        running[rows] = ok & ~converged[rows]
    return LBFGSResult(z, f, iterations, converged, evaluations)

"""The iterative ensemble Kalman smoother (iEnKS; Bocquet and Sakov 2012, 2014, QJRMS),
batched over B trials and N members: Gauss-Newton in the ensemble subspace over a
data-assimilation window (DAW) of ``lag`` grid steps, moved by ``shift`` steps.

The variant, and why:

* single data assimilation (SDA): each observation is assimilated once, in the first
  window whose end reaches it (the window's last ``shift`` steps, all of the first
  window). The prior at a window's start already carries the observations of the overlap
  (it is the previous analysis propagated ``shift`` steps), so MDA's balancing pass is not
  needed; DAPPER's iEnKS is SDA too (``MDA=False``, shift one cycle).
* by default the transform variant with the symmetric square root (DAPPER's ``'Sqrt'``,
  ``EPS = 1``): the sensitivities come from the ensemble itself, de-conditioned by T^-1;
* the control is the ensemble at the window start, x = x0 + X0^T (w + T_i): the cost
  J(w) = (N-1)/2 |w|^2 + 1/2 |y - H M(x)|^2_R is minimised by Gauss-Newton steps
  dw = H_w^-1 grad with H_w = (N-1) I + Y0 Y0^T, T = sqrt(N-1) H_w^-1/2, until
  |dw|^2 < ``tolerance`` N (DAPPER's ``wtol``) or ``iterations`` steps;
* inflation multiplies the smoothed anomalies at the window start before the shift
  (DAPPER's ``post_process``), optionally with DAPPER's random mean-preserving rotation;
* optionally a step-length control: a Gauss-Newton step that raised the cost is halved
  rather than linearised at the worse point (Bocquet and Sakov 2012 damp with
  Levenberg-Marquardt to the same end), so a strongly nonlinear window cannot run away;
* the bundle (finite-difference) variant is a setting: the anomalies are scaled by a small
  factor for the forecast and rescaled after it.

The observations of a window are stacked over its steps; an unobserved entry gets weight
zero, so trials observed at different steps (and partially observed channels) share one
batched computation; a trial with no new observation in a window keeps its prior there.
Members that blow up during the shift are replaced as in the EnKF
(``filter._repair_blown_up``); a trial whose window forecast blows up stops iterating and
keeps its last finite update.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pidm_bench.methods.ensemble.filter import FilterSettings, _repair_blown_up

# advances the members (b, N, n) of the batch's trials ``trials`` from grid step k to k + 1
Forecast = Callable[[np.ndarray, int, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class SmootherSettings:
    """``lag`` L and ``shift`` S of the window in grid steps (1 <= S <= L), at most
    ``iterations`` Gauss-Newton steps per window, stopped at |dw|^2 < ``tolerance`` N,
    ``inflation`` on the smoothed anomalies; blow-up handling as ``FilterSettings``;
    ``keep_members`` returns every member at every step (float32); ``bundle`` < 1 is the
    finite-difference (bundle) variant: the sensitivities come from the anomalies scaled
    by ``bundle`` and rescaled after the forecast (Bocquet and Sakov 2012 use 1e-4), 1 the
    transform variant; ``rotate`` applies a random mean-preserving rotation to the
    smoothed anomalies after each analysis (DAPPER's ``rot=True``), which keeps a
    deterministic square-root ensemble from collapsing onto a few outlying members in a
    strongly nonlinear regime; ``backtrack`` halves a Gauss-Newton step that raised the
    cost instead of linearising at the worse point (a step-length control in the spirit of
    Bocquet and Sakov 2012's Levenberg-Marquardt variant)."""

    lag: int
    shift: int
    iterations: int = 10
    tolerance: float = 1e-5
    inflation: float = 1.0
    blowup_bound: float = np.inf
    reset_jitter: float = 0.1
    min_healthy: int = 2
    keep_members: bool = False
    bundle: float = 1.0
    rotate: bool = False
    backtrack: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.shift <= self.lag:
            raise ValueError(f"iEnKS needs 1 <= shift <= lag, got lag {self.lag}, shift {self.shift}")
        if not 0.0 < self.bundle <= 1.0:
            raise ValueError(f"iEnKS bundle scale must be in (0, 1], got {self.bundle}")
        if self.iterations < 1:
            raise ValueError(f"iEnKS needs at least one iteration, got {self.iterations}")


@dataclass
class SmootherResult:
    """``mean`` (B, K, n): at step k the mean of the ensemble of the last window starting
    at or before k, i.e. its smoothed ensemble at the window start propagated to k (it has
    seen every observation up to that window's end, L - S + 1 or more steps after k); the
    last window gives every step from its start to the end. ``members`` (B, N, K, n) the
    same ensembles (float32) or None. ``window_ends`` (W,) the last step of each window,
    ``analysis_end`` (B, W, n) the analysis mean at each window end (DAPPER's ``rmse.a``:
    the last forecast plus the linearised final increment, so the model is not rerun; NaN
    for a window without new observations), ``iterations`` (B, W) Gauss-Newton steps used
    per window, ``final`` (B, N, n) the ensemble at the last step, ``resets`` (B,)
    replaced members, ``lost_at`` (B,) the step at which the ensemble was lost (-1: never;
    NaN from there on)."""

    mean: np.ndarray
    members: np.ndarray | None
    window_ends: np.ndarray
    analysis_end: np.ndarray
    iterations: np.ndarray
    final: np.ndarray
    resets: np.ndarray
    lost_at: np.ndarray


def windows(n_steps: int, lag: int, shift: int) -> list[tuple[int, int, int]]:
    """The windows over steps 0 .. n_steps-1 as (start, first new step, end): starts 0, S,
    2S, ..., ends min(start + L, n_steps - 1), until one ends at the last step."""
    out, start, previous_end = [], 0, -1
    while True:
        end = min(start + lag, n_steps - 1)
        out.append((start, previous_end + 1, end))
        if end == n_steps - 1:
            return out
        previous_end, start = end, start + shift


def run_smoother(
    initial: np.ndarray,
    forecast: Forecast,
    y: np.ndarray,
    mask: np.ndarray,
    obs_std: np.ndarray,
    rngs: Sequence[np.random.Generator],
    settings: SmootherSettings,
    channels: np.ndarray | None = None,
) -> SmootherResult:
    """Smooth observations ``y`` (B, K, m) of the first m components (or of the state
    channels ``channels`` (m,) bool marks) where ``mask`` (B, K) is set, from the prior
    ensemble ``initial`` (B, N, n) at step 0; ``obs_std`` (m,) or (B, m) is the noise std;
    ``rngs`` (one per trial) draw only the member resets, so a trial's result does not
    depend on its batch."""
    n_trials, n_members, n_comp = initial.shape
    n_steps, m = mask.shape[1], y.shape[-1]
    seen = np.arange(m) if channels is None else np.flatnonzero(channels)
    inv_std = 1.0 / np.broadcast_to(np.asarray(obs_std, dtype=float), (n_trials, m))[:, seen]
    plan = windows(n_steps, settings.lag, settings.shift)
    mean = np.full((n_trials, n_steps, n_comp), np.nan)
    members = (
        np.full((n_trials, n_members, n_steps, n_comp), np.nan, np.float32) if settings.keep_members else None
    )
    analysis_end = np.full((n_trials, len(plan), n_comp), np.nan)
    iterations = np.zeros((n_trials, len(plan)), dtype=int)
    resets = np.zeros(n_trials, dtype=int)
    lost_at = np.full(n_trials, -1)
    repair = FilterSettings(
        blowup_bound=settings.blowup_bound,
        reset_jitter=settings.reset_jitter,
        min_healthy=settings.min_healthy,
    )
    ensemble = np.array(initial, dtype=float)
    for w_index, (start, first_new, end) in enumerate(plan):
        new = slice(first_new, end + 1)
        weight = (mask[:, new, None] & (lost_at < 0)[:, None, None]) * inv_std[:, None, :]
        observed = np.flatnonzero(weight.any(axis=(1, 2)))
        if observed.size:
            y_new = np.nan_to_num(y[observed, new][..., seen])
            smoothed, end_mean, used = _window_analysis(
                ensemble[observed],
                observed,
                forecast,
                start,
                first_new,
                end,
                y_new,
                weight[observed],
                seen,
                settings,
            )
            ensemble[observed] = smoothed
            analysis_end[observed, w_index] = end_mean
            iterations[observed, w_index] = used
            # inflation where an analysis was made, as the EnKF inflates at its analyses only
            centre = ensemble[observed].mean(axis=1, keepdims=True)
            spread = settings.inflation * (ensemble[observed] - centre)
            if settings.rotate:
                spread = (
                    np.stack([_mean_preserving_rotation(rngs[int(b)], n_members) for b in observed]) @ spread
                )
            ensemble[observed] = centre + spread
        last = n_steps - 1 if end == n_steps - 1 else start + settings.shift - 1
        for k in range(start, last + 1):
            if k > start:
                with np.errstate(all="ignore"):  # blown-up members are repaired just below
                    ensemble = forecast(ensemble, k - 1, np.arange(n_trials))
                _repair_blown_up(ensemble, lost_at, k, rngs, repair, m, resets)
            mean[:, k] = ensemble.sum(axis=1) / n_members
            if members is not None:
                members[:, :, k] = ensemble
        if last < n_steps - 1:
            with np.errstate(all="ignore"):
                ensemble = forecast(ensemble, last, np.arange(n_trials))
            _repair_blown_up(ensemble, lost_at, last + 1, rngs, repair, m, resets)
    return SmootherResult(
        mean, members, np.array([w[2] for w in plan]), analysis_end, iterations, ensemble, resets, lost_at
    )


def _forecast_window(
    ensemble: np.ndarray,
    trials: np.ndarray,
    forecast: Forecast,
    start: int,
    first_new: int,
    end: int,
    seen: np.ndarray,
    bound: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Members (b, N, n) from ``start`` to ``end``: the observed components at the new
    steps (b, N, J, m'), the members at ``end``, and per trial whether every member stayed
    finite and within ``bound`` in its observed components."""
    at_new = []
    x = ensemble
    with np.errstate(all="ignore"):  # a blow-up is caught by ``ok`` below
        for k in range(start, end + 1):
            if k > start:
                x = forecast(x, k - 1, trials)
            if k >= first_new:
                at_new.append(x[..., seen])
        predicted = np.stack(at_new, axis=2)
        ok = np.isfinite(predicted).all(axis=(1, 2, 3)) & np.isfinite(x).all(axis=(1, 2))
        ok &= np.abs(np.nan_to_num(predicted, nan=np.inf)).max(axis=(1, 2, 3)) <= bound
    return predicted, x, ok


def _window_analysis(
    prior: np.ndarray,
    trials: np.ndarray,
    forecast: Forecast,
    start: int,
    first_new: int,
    end: int,
    y: np.ndarray,
    weight: np.ndarray,
    seen: np.ndarray,
    settings: SmootherSettings,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Newton over one window for b trials: the smoothed ensemble at ``start``
    (b, N, n), the analysis mean at ``end`` (b, n) and the iterations used (b,). ``y``
    (b, J, m') are the new observations, ``weight`` (b, J, m') 1/std where observed, else
    0 (the whitened misfit of an unobserved entry is zero)."""
    b, n_members, _ = prior.shape
    n1 = n_members - 1
    x0 = prior.mean(axis=1, keepdims=True)
    anomalies = prior - x0
    w = np.zeros((b, n_members))
    transform = np.broadcast_to(np.eye(n_members), (b, n_members, n_members)).copy()
    inverse = transform.copy()
    previous = transform.copy()
    step = np.zeros((b, n_members))
    end_state = np.full((b, n_members, prior.shape[-1]), np.nan)
    anomalies_f = np.full_like(end_state, np.nan)
    used = np.zeros(b, dtype=int)
    active = np.ones(b, dtype=bool)
    best_cost = np.full(b, np.inf)
    flat_y, flat_w = y.reshape(b, -1), weight.reshape(b, -1)
    for iteration in range(settings.iterations):
        idx = np.flatnonzero(active)
        if not idx.size:
            break
        members = x0[idx] + (w[idx, None, :] + settings.bundle * transform[idx]) @ anomalies[idx]
        predicted, at_end, ok = _forecast_window(
            members, trials[idx], forecast, start, first_new, end, seen, settings.blowup_bound
        )
        active[idx[~ok]] = False  # keeps its last finite update
        idx, predicted, at_end = idx[ok], predicted[ok], at_end[ok]
        if not idx.size:
            break
        if settings.bundle != 1.0:  # undo the bundle's scaling of the anomalies
            predicted = _rescale(predicted, 1.0 / settings.bundle)
            at_end = _rescale(at_end, 1.0 / settings.bundle)
        predicted = predicted.reshape(len(idx), n_members, -1)
        predicted_mean = predicted.mean(axis=1)
        misfit = (flat_y[idx] - predicted_mean) * flat_w[idx]
        if settings.backtrack:
            cost = 0.5 * (n1 * np.sum(w[idx] ** 2, axis=1) + np.sum(misfit**2, axis=1))
            worse = cost > best_cost[idx]
            rejected = idx[worse]
            # halve the last step instead of taking a Gauss-Newton step from a worse point
            w[rejected] -= 0.5 * step[rejected]
            step[rejected] *= 0.5
            used[rejected] += 1
            active[rejected[np.sum(step[rejected] ** 2, axis=1) < settings.tolerance * n_members]] = False
            keep = ~worse
            idx, predicted, predicted_mean, misfit, at_end = (
                idx[keep],
                predicted[keep],
                predicted_mean[keep],
                misfit[keep],
                at_end[keep],
            )
            best_cost[idx] = cost[keep]
        end_state[idx] = at_end
        if iteration == 0:
            anomalies_f[idx] = at_end - at_end.mean(axis=1, keepdims=True)
        obs_anomalies = (predicted - predicted_mean[:, None]) * flat_w[idx, None]
        # de-condition: the anomalies came from the current transform T, the control's
        # basis is the prior's
        y0 = inverse[idx] @ obs_anomalies
        hessian = n1 * np.eye(n_members) + y0 @ np.swapaxes(y0, 1, 2)
        eigval, eigvec = np.linalg.eigh(hessian)
        # the Hessian is (N-1) I plus a Gram matrix: eigenvalues below N-1 are round-off
        eigval = np.maximum(eigval, n1)
        gradient = np.einsum("bip,bp->bi", y0, misfit) - n1 * w[idx]
        dw = np.einsum("bij,bj,bkj,bk->bi", eigvec, 1.0 / eigval, eigvec, gradient)
        previous[idx] = transform[idx]
        transform[idx] = (eigvec * np.sqrt(n1 / eigval)[:, None, :]) @ np.swapaxes(eigvec, 1, 2)
        inverse[idx] = (eigvec * np.sqrt(eigval / n1)[:, None, :]) @ np.swapaxes(eigvec, 1, 2)
        w[idx] += dw
        step[idx] = dw
        used[idx] += 1
        active[idx[np.sum(dw**2, axis=1) < settings.tolerance * n_members]] = False
    smoothed = x0 + (w[:, None, :] + transform) @ anomalies
    increment = (step[:, None, :] + transform - previous) @ anomalies_f
    return smoothed, (end_state + increment).mean(axis=1), used


def _rescale(ensemble: np.ndarray, factor: float) -> np.ndarray:
    """The members' anomalies about their mean (over axis 1) multiplied by ``factor``."""
    centre = ensemble.mean(axis=1, keepdims=True)
    return centre + factor * (ensemble - centre)


def _mean_preserving_rotation(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random orthogonal (n, n) matrix that maps the ones vector to itself (so the
    anomalies stay centred): the identity on 1/sqrt(n) and a Haar-random rotation on its
    orthogonal complement."""
    ones = np.full((n, 1), 1.0 / np.sqrt(n))
    basis = np.linalg.qr(np.hstack([ones, rng.standard_normal((n, n - 1))]))[0][:, 1:]
    q, r = np.linalg.qr(rng.standard_normal((n - 1, n - 1)))
    q *= np.sign(np.diag(r))  # Haar measure, not QR's sign convention
    return ones @ ones.T + basis @ q @ basis.T

"""The cycling stochastic EnKF: forecast every member with the model, analyse at the
observed steps, count and repair blown-up members, and (for the smoother) keep the
backward gains. Everything is batched over B trials and N members; the only Python loops
are over time steps and, when drawing a trial's own random numbers, over trials.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pidm_bench.methods.ensemble.analysis import deterministic_analysis, perturbed_obs_analysis
from pidm_bench.methods.ensemble.smoother import rts_gain

Forecast = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class FilterSettings:
    """``inflation``: factor on the analysis anomalies; ``regularisation``: eps I added to
    P^f in the gain; a member is blown up when non-finite or when an observed component
    exceeds ``blowup_bound`` in magnitude, and is then replaced by a randomly chosen healthy
    member of its trial plus Gaussian jitter of ``reset_jitter`` times the healthy
    ensemble's std per component; a trial with fewer than ``min_healthy`` healthy members
    has lost its ensemble. ``keep_gains`` stores the RTS backward gains; ``keep_members``
    the analysis members at every step (the method's samples), and with ``keep_gains`` the
    forecast members too (the smoother's members need both)."""

    inflation: float = 1.0
    regularisation: float = 0.0
    blowup_bound: float = np.inf
    reset_jitter: float = 0.1
    min_healthy: int = 2
    keep_gains: bool = False
    keep_members: bool = False
    # the analysis: the stochastic EnKF's perturbed observations, or the DEnKF's
    # deterministic half-gain anomaly update (calibration against Sakov and Oke 2008)
    deterministic: bool = False


@dataclass
class FilterResult:
    """Per trial and step: ``mean_f`` (B, L, n) forecast means, ``mean_a`` (B, L, n) means
    after the analysis (the forecast mean where nothing was observed), ``gains``
    (B, L-1, n, n) RTS gains or None, ``final`` (B, N, n) the last ensemble, ``resets`` (B,)
    repaired members, ``analyses`` (B,) analysis steps, ``lost_at`` (B,) the step at which
    the ensemble was lost (-1: never), ``members_a`` and ``members_f`` (B, N, L, n) the
    analysis and forecast members or None, in float32 (samples to score, not state to
    compute with: half the memory, and the means above stay those of the float64 members).
    A lost trial's means are NaN from that step on."""

    mean_f: np.ndarray
    mean_a: np.ndarray
    gains: np.ndarray | None
    final: np.ndarray
    resets: np.ndarray
    analyses: np.ndarray
    lost_at: np.ndarray
    members_a: np.ndarray | None = None
    members_f: np.ndarray | None = None


def run_filter(
    initial: np.ndarray,
    forecast: Forecast,
    y: np.ndarray,
    mask: np.ndarray,
    obs_std: np.ndarray,
    rngs: Sequence[np.random.Generator],
    settings: FilterSettings,
    channels: np.ndarray | None = None,
) -> FilterResult:
    """Assimilate observations ``y`` (B, L, m) of the first m components where ``mask``
    (B, L) is set, starting from ``initial`` (B, N, n) at step 0 (analysed there too if
    observed). ``forecast`` maps an ensemble (B, N, n) one step ahead; ``obs_std`` (m,) or
    (B, m) is the observation noise std; ``rngs`` holds one generator per trial, so a
    trial's result does not depend on its batch. ``channels`` (m,) bool marks the observed
    state channels under partial observation (default all); ``y`` is NaN in the others."""
    n_trials, n_members, n_comp = initial.shape
    n_steps, m = mask.shape[1], y.shape[-1]
    obs_std = np.broadcast_to(np.asarray(obs_std, dtype=float), (n_trials, m))
    seen = np.arange(m) if channels is None else np.flatnonzero(channels)
    mean_f = np.empty((n_trials, n_steps, n_comp))
    mean_a = np.empty((n_trials, n_steps, n_comp))
    gains = np.full((n_trials, n_steps - 1, n_comp, n_comp), np.nan) if settings.keep_gains else None
    resets = np.zeros(n_trials, dtype=int)
    analyses = np.zeros(n_trials, dtype=int)
    lost_at = np.full(n_trials, -1)
    members_shape = (n_trials, n_members, n_steps, n_comp)
    members_a = np.empty(members_shape, dtype=np.float32) if settings.keep_members else None
    keep_f = settings.keep_members and settings.keep_gains
    members_f = np.empty(members_shape, dtype=np.float32) if keep_f else None
    ensemble = np.array(initial, dtype=float)
    for k in range(n_steps):
        if k > 0:
            previous = ensemble
            with np.errstate(all="ignore"):  # blown-up members are handled just below
                ensemble = forecast(previous)
            repaired = _repair_blown_up(ensemble, lost_at, k, rngs, settings, m, resets)
            if gains is not None:
                _store_gains(gains[:, k - 1], previous, ensemble, lost_at, repaired)
        mean_f[:, k] = mean_a[:, k] = ensemble.sum(axis=1) / n_members
        if members_f is not None:
            members_f[:, :, k] = ensemble
        observed = np.flatnonzero(mask[:, k] & (lost_at < 0))
        if observed.size:
            forecast_obs = (ensemble[observed], y[observed, k][:, seen], obs_std[observed][:, seen])
            if settings.deterministic:
                ensemble[observed] = deterministic_analysis(
                    *forecast_obs, settings.inflation, settings.regularisation, seen
                )
            else:
                noise = np.stack([rngs[b].standard_normal((n_members, len(seen))) for b in observed])
                ensemble[observed] = perturbed_obs_analysis(
                    *forecast_obs, noise, settings.inflation, settings.regularisation, seen
                )
            mean_a[observed, k] = ensemble[observed].sum(axis=1) / n_members
            analyses[observed] += 1
        if members_a is not None:
            members_a[:, :, k] = ensemble
    return FilterResult(mean_f, mean_a, gains, ensemble, resets, analyses, lost_at, members_a, members_f)


def _repair_blown_up(
    ensemble: np.ndarray,
    lost_at: np.ndarray,
    step: int,
    rngs: Sequence[np.random.Generator],
    settings: FilterSettings,
    m: int,
    resets: np.ndarray,
) -> dict[int, np.ndarray]:
    """Replace blown-up members in place (counted in ``resets``); mark trials whose ensemble
    is lost in ``lost_at`` and fill them with NaN. Returns, per repaired trial, the indices
    of its members that were not replaced."""
    repaired: dict[int, np.ndarray] = {}
    with np.errstate(invalid="ignore"):
        # The common case in one pass: the max is NaN (and the test False) if any entry is.
        if np.abs(ensemble[..., :m]).max() <= settings.blowup_bound and np.isfinite(ensemble).all():
            return repaired
        healthy = np.isfinite(ensemble).all(axis=-1) & (
            np.abs(ensemble[..., :m]).max(axis=-1) <= settings.blowup_bound
        )
    for b in np.flatnonzero((lost_at < 0) & ~healthy.all(axis=1)):
        good, bad = np.flatnonzero(healthy[b]), np.flatnonzero(~healthy[b])
        if good.size < settings.min_healthy:
            lost_at[b] = step
            ensemble[b] = np.nan
            continue
        pool = ensemble[b, good]
        picks = rngs[b].integers(good.size, size=bad.size)
        jitter = rngs[b].standard_normal((bad.size, ensemble.shape[-1]))
        ensemble[b, bad] = pool[picks] + settings.reset_jitter * pool.std(axis=0) * jitter
        resets[b] += bad.size
        repaired[b] = good
    return repaired


def _store_gains(
    out: np.ndarray,
    previous: np.ndarray,
    ensemble: np.ndarray,
    lost_at: np.ndarray,
    repaired: dict[int, np.ndarray],
) -> None:
    """RTS gains of one step into ``out`` (B, n, n); a repaired trial's gain uses only the
    members that were propagated, not replaced, since only they link the two steps."""
    alive = np.flatnonzero(lost_at < 0)
    if alive.size:
        out[alive] = rts_gain(previous[alive], ensemble[alive])
    for b, good in repaired.items():
        # previous[b][None, good], not previous[b, None, good]: numpy moves the dimension of
        # the advanced indices b and good in front of the new axis, (G, 1, n) (G one-member
        # ensembles, a zero gain), where (1, G, n) is meant.
        out[b] = rts_gain(previous[b][None, good], ensemble[b][None, good])[0]

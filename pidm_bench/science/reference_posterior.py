"""The reference posterior of one trial of a deterministic system: the exact (strong
constraint) posterior over the initial state x0 and the parameters theta given the
trial's noisy observations, drawn by self-normalised importance sampling, against which
every method's samples are scored (``energy_distance``).

The systems are deterministic, so (x0, theta) fixes the whole trajectory and the
posterior lives in D + P dimensions: p(x0, theta | y) is proportional to
prod_k N(y_k; x_k(x0, theta), R) times a uniform prior on theta over the split's range and
a flat prior on x0 (the law of the state after the data's transient has no closed form;
with 100 observed steps of every channel the likelihood dominates it).

Sampler: the mode is found by Gauss-Newton least squares (``scipy.optimize.least_squares``)
started at the given point (the harness passes the truth: this is the judge, not a method,
and the truth lies in the posterior's typical set), the Laplace covariance is
(J^T R^-1 J)^-1 there, and proposals are drawn from a multivariate Student-t (5 degrees of
freedom, scale 1.5 times the Laplace one, so its tails cover the posterior's) and weighted by
posterior over proposal. The weighted estimate is exact as the number of proposals grows
(self-normalised importance sampling is consistent); its convergence is shown by the
effective sample size (Kish: 1 / sum w^2) and by the energy distance between two
independent draws of the reference, the floor of any method's distance.

Where it cannot be used: over a chaotic trajectory the map x0 -> x_L stretches by
exp(lambda_1 t_L) (Lorenz-63 at lambda_1 ~ 1 over t_L = 50: ~e^50), so the posterior's
width in x0 falls far below float64's resolution and no sampler in double precision can
draw it; the study takes the trials whose own Lyapunov spectrum is not chaotic (fixed
points and cycles) and says so. The forward map is RK4 with ``substeps`` steps per sample
interval; ``forward_error`` measures it against the frozen truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize, stats
from scipy.spatial.distance import cdist

from pidm_bench.science.integrators import rk4_integrate
from pidm_bench.systems import System

T_DEGREES_OF_FREEDOM = 5
PROPOSAL_SCALE = 1.5
# an ESS below this share of the proposals moves the proposal to the weighted draws
ADAPT_BELOW = 0.05


def forward(
    system: System, x0: np.ndarray, params: np.ndarray, *, steps: int, dt: float, substeps: int
) -> np.ndarray:
    """Trajectories (N, steps, D) from the initial states ``x0`` (N, D) under ``params``
    (N, P), sampled every ``dt`` (the first sample is ``x0``)."""
    x = np.array(x0, dtype=float)
    p = np.asarray(params, dtype=float)
    out = np.empty((x.shape[0], steps, x.shape[1]))
    out[:, 0] = x
    with np.errstate(over="ignore", invalid="ignore"):  # a proposal far out may blow up: -inf weight
        for k in range(1, steps):
            x = rk4_integrate(system.vector_field, x, p, dt, substeps)
            out[:, k] = x
    return out


@dataclass(frozen=True)
class Observations:
    """One trial's data: ``y`` (L, D) noisy values (NaN where not observed), ``noise_std``
    (D,) in the same physical units, ``dt`` the sample spacing, ``ranges`` (P, 2) the
    uniform prior's box on the parameters."""

    y: np.ndarray
    noise_std: np.ndarray
    dt: float
    ranges: np.ndarray

    @property
    def observed(self) -> np.ndarray:
        return np.isfinite(self.y)


def _log_likelihood(traj: np.ndarray, obs: Observations) -> np.ndarray:
    """Gaussian log-likelihood (N,) of the trajectories (N, L, D), up to a constant."""
    seen = obs.observed
    z = (traj[:, seen] - obs.y[seen]) / np.broadcast_to(obs.noise_std, obs.y.shape)[seen]
    value = -0.5 * np.sum(z * z, axis=1)
    return np.where(np.isfinite(value), value, -np.inf)


def _inside(params: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    return np.all((params >= ranges[:, 0]) & (params <= ranges[:, 1]), axis=-1)


@dataclass(frozen=True)
class ReferencePosterior:
    """Equally weighted draws: ``states`` (M, L, D), ``params`` (M, P); ``mode`` (D + P,)
    and ``laplace_cov`` the Gaussian approximation the proposals came from;
    ``ess`` the effective sample size of the ``proposals`` weighted ones (its share of them
    says how good the proposal was), ``rounds`` the proposals drawn to reach it."""

    states: np.ndarray
    params: np.ndarray
    mode: np.ndarray
    laplace_cov: np.ndarray
    ess: float
    proposals: int
    rounds: int = 1


def posterior_mode(
    system: System, obs: Observations, *, start: np.ndarray, substeps: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """The posterior mode (D + P,) and its Gauss-Newton covariance (J^T R^-1 J)^-1, by
    bounded least squares from ``start``; the Jacobian by forward differences, the D + P
    perturbed trajectories integrated as one batch (one forward pass per Jacobian)."""
    d, steps = system.state_dim, obs.y.shape[0]
    seen = obs.observed
    std = np.broadcast_to(obs.noise_std, obs.y.shape)[seen]

    def residuals_of(z: np.ndarray) -> np.ndarray:  # (N, D + P) -> (N, observed entries)
        traj = forward(system, z[:, :d], z[:, d:], steps=steps, dt=obs.dt, substeps=substeps)
        return (traj[:, seen] - obs.y[seen]) / std

    def jacobian(z: np.ndarray) -> np.ndarray:
        h = np.sqrt(np.finfo(float).eps) * np.maximum(1.0, np.abs(z))
        r = residuals_of(np.vstack([z, z + np.diag(h)]))
        return ((r[1:] - r[0]) / h[:, None]).T

    lower = np.concatenate([np.full(d, -np.inf), obs.ranges[:, 0]])
    upper = np.concatenate([np.full(d, np.inf), obs.ranges[:, 1]])
    fit = optimize.least_squares(
        lambda z: residuals_of(z[None])[0],
        np.clip(start, lower, upper),
        jac=jacobian,
        bounds=(lower, upper),
        x_scale="jac",
        # enough from a start in the posterior's bulk; an unconverged mode only widens the
        # proposal's mismatch, which the weights correct and the ESS shows
        max_nfev=100,
    )
    # the pseudo-inverse: a parameter the data cannot see (a flat direction) gets a wide,
    # finite proposal instead of a singular one
    cov = np.linalg.pinv(fit.jac.T @ fit.jac)
    return fit.x, 0.5 * (cov + cov.T)


def _weighted_draws(
    system: System,
    obs: Observations,
    proposal: Any,
    *,
    proposals: int,
    rng: np.random.Generator,
    chunk: int,
    substeps: int,
) -> tuple[np.ndarray, np.ndarray]:
    """``proposals`` points (N, D + P) from ``proposal`` and their normalised importance
    weights (posterior over proposal; 0 outside the prior's box)."""
    d, steps = system.state_dim, obs.y.shape[0]
    points = np.asarray(proposal.rvs(size=proposals, random_state=rng)).reshape(proposals, -1)
    log_w = np.full(proposals, -np.inf)
    for lo in range(0, proposals, chunk):
        z = points[lo : lo + chunk]
        inside = _inside(z[:, d:], obs.ranges)
        if not inside.any():
            continue
        traj = forward(system, z[inside, :d], z[inside, d:], steps=steps, dt=obs.dt, substeps=substeps)
        idx = np.arange(lo, lo + len(z))[inside]
        log_w[idx] = _log_likelihood(traj, obs) - proposal.logpdf(z[inside])
    if not np.isfinite(log_w).any():
        raise ValueError("every proposal has zero posterior weight: the mode search failed")
    w = np.exp(log_w - log_w.max())
    return points, w / w.sum()


def reference_posterior(
    system: System,
    obs: Observations,
    *,
    mode: np.ndarray,
    cov: np.ndarray,
    proposals: int,
    draws: int,
    seed: int,
    substeps: int = 4,
    rounds: int = 3,
    chunk: int = 2048,
) -> ReferencePosterior:
    """The posterior of one trial by importance sampling (module docstring): ``proposals``
    weighted Student-t draws around ``mode`` with the Laplace covariance ``cov``
    (``posterior_mode``), resampled (systematic) to ``draws`` equally weighted ones. Where
    the weights are too uneven (ESS under ``ADAPT_BELOW`` of the proposals: the Laplace
    approximation is poor), the proposal is moved to the weighted draws' mean and
    covariance and drawn again, up to ``rounds`` times (adaptive importance sampling; each
    round is a valid estimate on its own, the last one is kept)."""
    d, steps = system.state_dim, obs.y.shape[0]
    rng = np.random.default_rng(seed)
    loc, shape = mode, PROPOSAL_SCALE**2 * cov
    for round_ in range(1, rounds + 1):
        proposal = stats.multivariate_t(loc=loc, shape=shape, df=T_DEGREES_OF_FREEDOM, allow_singular=True)
        points, w = _weighted_draws(
            system, obs, proposal, proposals=proposals, rng=rng, chunk=chunk, substeps=substeps
        )
        ess = float(1.0 / np.sum(w * w))
        if ess >= ADAPT_BELOW * proposals or round_ == rounds:
            break
        loc = w @ points
        centred = points - loc
        shape = PROPOSAL_SCALE**2 * (centred.T * w) @ centred
    # systematic resampling: one uniform offset, draws evenly spaced through the weights' CDF
    positions = (rng.random() + np.arange(draws)) / draws
    chosen = np.minimum(np.searchsorted(np.cumsum(w), positions), proposals - 1)
    z = points[chosen]
    states = forward(system, z[:, :d], z[:, d:], steps=steps, dt=obs.dt, substeps=substeps)
    return ReferencePosterior(states, z[:, d:], mode, cov, ess, proposals, round_)


def mean_pairwise_distance(x: np.ndarray) -> float:
    """E|X - X'| over the distinct pairs of the trajectories ``x`` (n, L, D), |.| the root
    mean square over the L x D entries; 0 for one trajectory."""
    flat = np.asarray(x, dtype=float).reshape(len(x), -1)
    n = len(flat)
    return 0.0 if n < 2 else float(cdist(flat, flat).sum() / (n * (n - 1)) / np.sqrt(flat.shape[1]))


def energy_distance(a: np.ndarray, b: np.ndarray, *, b_within: float | None = None) -> float:
    """The energy distance 2 E|A - B| - E|A - A'| - E|B - B'| between two sets of
    trajectories ``a`` (n, L, D) and ``b`` (m, L, D), each trajectory one point, |.| the
    root mean square over its L x D entries (so it is in the state's units, like the RMSE).
    The within-set means are over distinct pairs (unbiased); one trajectory (a point
    estimate) has no within term. Zero when both sets come from one distribution; a point
    mass at the posterior mean scores the posterior's E|B - B'| / 2 or more. ``b_within``:
    ``mean_pairwise_distance(b)`` where already known (one reference, many methods)."""
    flat_a = np.asarray(a, dtype=float).reshape(len(a), -1)
    flat_b = np.asarray(b, dtype=float).reshape(len(b), -1)
    between = float(cdist(flat_a, flat_b).mean()) / np.sqrt(flat_a.shape[1])
    within_b = mean_pairwise_distance(b) if b_within is None else b_within
    return 2.0 * between - mean_pairwise_distance(a) - within_b

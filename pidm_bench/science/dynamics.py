"""The science of a system's dynamics card: its Lyapunov spectrum, Kaplan-Yorke dimension,
stiffness and regime, for any batch of orbits (the card takes the canonical parameters and
every test trajectory).

One implementation serves every system. The Jacobian ``J = df/dx`` comes from the torch
vector field by reverse-mode autograd. The Lyapunov spectrum is computed by the QR method
of Benettin et al. (1980) and Shimada & Nagashima (1979): the state is advanced with the
Dormand-Prince 5 step of :mod:`pidm_bench.science.integrators` at a fixed step ``h``; every
``qr_every`` steps the Jacobian ``M`` of that stretch of the numerical flow (by autograd
through the steps) carries an orthonormal frame ``Q``, ``M Q = Q' R`` is re-orthonormalised
by QR, and ``lambda_i`` is the time average of ``log |R_ii|``. Differentiating an explicit
Runge-Kutta step gives exactly the same Runge-Kutta step applied to the tangent equation
``dv/dt = J(x) v`` (differentiation and Runge-Kutta discretisation commute), so this is
DP5 integration of the state and its tangent vectors together.

Settings per system (:data:`SETTINGS`) are justified where they are defined; the tolerance
that decides which exponents count as zero is :func:`zero_tolerance`. The card these make
of a system is :mod:`pidm_bench.store.dynamics_card` (its model and its assembly from the
test sets), rendered as Markdown by :mod:`pidm_bench.render.dynamics` and written for every
system by :mod:`pidm_bench.execution.dynamics`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from pidm_bench.science.integrators import dp5_step
from pidm_bench.systems.base import VectorField

REGIMES = ("hyperchaotic", "chaotic", "periodic", "fixed_point", "unbounded")
# A zero exponent's finite-time estimate is (1/T) log of a bounded ratio (speeds along the
# orbit, the frame's first projection), so it decays like 1/T. On the 300 test orbits, the
# exponent nearest 0 of every orbit that neither settles nor escapes is within 2.9 / T
# (4.8 / T for Lorenz-96, whose dense spectrum has genuine exponents that small), except one
# Rabinovich-Fabrikant orbit (7.7 / T) whose average holds a chaotic transient, which the
# standard-error rule of positive_count catches; hence 5 / T.
ZERO_EXPONENT_SCALE = 5.0
# Jacobian eigenvalues with |Re mu| below this fraction of the spectral radius count as zero
# in the stiffness ratio (a purely oscillatory mode has no decay rate to compare).
ZERO_EIGENVALUE_FRACTION = 1e-9


@dataclass(frozen=True)
class SpectrumSettings:
    """How a spectrum is integrated: DP5 steps of ``h``, a QR re-orthonormalisation every
    ``qr_every`` steps, ``transient`` time units for the frame to align with the Oseledets
    directions (and the orbit to settle) before ``duration`` time units are averaged,
    split into ``blocks`` consecutive blocks for the standard error."""

    h: float
    transient: float
    duration: float
    qr_every: int
    blocks: int = 10


# h: the Jacobian spectral radius rho(J) on the test windows is at most 27 (Lorenz-63),
# 26 (Hyper5D), 18 (Rossler, in its brief z spikes), 22 (Lorenz-96) and 12
# (Rabinovich-Fabrikant), so rho h <= 0.6, inside DP5's stability region (about 3.3);
# Rossler takes h = 0.025 since at 0.05 its spikes reach rho h = 0.9. Accuracy: at h = 0.02
# the Lorenz-63 and Hyper5D exponents sum to their constant trace within 2e-5; at h = 0.025,
# 16 Rossler orbits of 4000 time units give lambda_1 = 0.0729 +- 0.0004 (published 0.0714).
# qr_every: the frame's columns drift apart by exp((lambda_1 - lambda_D) h qr_every) between
# QRs, at most exp(1.6), harmless in float64.
# duration: long enough that the zero tolerance 5 / T separates the weakest chaos and the
# slowest fixed points seen from zero (Lorenz-63 OOD foci decay at >= 0.057; Rossler and
# Rabinovich-Fabrikant orbits have exponents of 0.01, hence 1000 time units there).
# transient: Rossler and Rabinovich-Fabrikant have slowly contracting directions
# (lambda_2 ~ -0.01) and slow approaches to their attractors, hence 100 time units.
SETTINGS: dict[str, SpectrumSettings] = {
    "lorenz63": SpectrumSettings(h=0.02, transient=20.0, duration=200.0, qr_every=5),
    "rossler": SpectrumSettings(h=0.025, transient=100.0, duration=1000.0, qr_every=8),
    "hyper5d": SpectrumSettings(h=0.02, transient=20.0, duration=200.0, qr_every=5),
    "lorenz96": SpectrumSettings(h=0.025, transient=10.0, duration=60.0, qr_every=5),
    "rabinovich_fabrikant": SpectrumSettings(h=0.05, transient=100.0, duration=1000.0, qr_every=4),
    # The premise systems. Chaotic Rabinovich-Fabrikant reaches rho(J) ~ 15 (h = 0.02:
    # rho h <= 0.3). Hyperchaotic Rossler's z spikes reach |x| ~ 130 and rho(J) ~ 130, hence
    # h = 0.01; its lambda_2 ~ 0.02 needs 1000 time units for a zero tolerance of 0.005.
    # Hindmarsh-Rose (in time units of 5) reaches rho(J) ~ 64 on its spikes (h = 0.02:
    # rho h <= 1.3) and its lambda_1 ~ 0.07 sits beside a slow direction of about -0.03,
    # hence 1000 time units; 100 of transient let the slow variable z (rate 5 r ~ 0.03) settle.
    "rabinovich_fabrikant_chaotic": SpectrumSettings(h=0.02, transient=100.0, duration=1000.0, qr_every=5),
    "hyper_rossler": SpectrumSettings(h=0.01, transient=100.0, duration=1000.0, qr_every=5),
    "hindmarsh_rose": SpectrumSettings(h=0.02, transient=100.0, duration=1000.0, qr_every=5),
}


@dataclass(frozen=True)
class Reference:
    """A published spectrum (``None`` where an exponent is not given) and its source, with
    the number of positive exponents and a note where the comparison needs one."""

    exponents: tuple[float | None, ...]
    kaplan_yorke: float | None
    source: str
    n_positive: int | None = None
    note: str | None = None


LITERATURE: dict[str, Reference] = {
    "lorenz63": Reference(
        (0.906, 0.0, -14.57), 2.06, "(sigma, rho, beta) = (10, 28, 8/3), e.g. Sprott (2003)"
    ),
    "rossler": Reference((0.071, 0.0, -5.39), 2.01, "(a, b, c) = (0.2, 0.2, 5.7), e.g. Sprott (2003)"),
    "lorenz96": Reference(
        (1.52,),
        13.4,
        "N = 20 variables at F = 8, this suite's size (reference values): lambda_1 about "
        "1.50-1.55, 6 positive exponents, Kaplan-Yorke dimension about 13.4",
        n_positive=6,
        note="N = 40 (Lorenz 1996; Lorenz and Emanuel 1998), the size most papers use and the "
        "paper's 'about 13 positive exponents', has lambda_1 about 1.69 and 12-13 positive: the "
        "unstable modes are roughly a fixed fraction of the ring (an extensive spectrum), so half "
        "the variables carry half the positive exponents and a slightly smaller lambda_1",
    ),
    "rabinovich_fabrikant": Reference(
        (0.0, -0.04, -0.04),
        1.0,
        "(alpha, gamma) = (0.14, 0.1): a stable limit cycle (Danca and Romera 2008); the exponents "
        "sum to the constant divergence 2 (gamma - alpha) = -0.08",
        n_positive=0,
        note="the system is chaotic elsewhere: at (alpha, gamma) = (0.98, 0.1) (Rabinovich and "
        "Fabrikant 1979) and at (1.1, 0.87), lambda_1 about 0.20 (Danca and Chen 2004; this suite's "
        "rabinovich_fabrikant_chaotic)",
    ),
    "rabinovich_fabrikant_chaotic": Reference(
        (0.198, 0.0, -0.658),
        2.30,
        "(alpha, gamma) = (1.1, 0.87): chaotic (Danca and Chen 2004; their a is gamma and b is "
        "alpha); dysts lists 0.242, 0, -0.672",
        n_positive=1,
        note="coexisting and hidden attractors and a dependence on the integration step are "
        "documented (Danca et al., arXiv 1511.07765, 1509.09206)",
    ),
    "hyper_rossler": Reference(
        (0.11, 0.02, 0.0, -25.0),
        3.005,
        "(a, b, c, d) = (0.25, 3, 0.5, 0.05): Wolf, Swift, Swinney and Vastano (1985), table 1",
        n_positive=2,
    ),
}


def step_error(f: VectorField, orbit: np.ndarray, p: np.ndarray, h: float) -> np.ndarray:
    """The local error of one DP5 step of ``h`` from each state of ``orbit`` (..., D) with
    parameters ``p`` (..., P), relative to ``max(1, |x|_inf)``: the difference between one
    step of ``h`` and two of ``h / 2``, Richardson-scaled by ``1 / (1 - 2^-5)`` (a 5th-order
    step). Its size beside the data solver's ``rtol`` says whether the spectrum's orbit is
    integrated at the data's accuracy."""
    x = np.asarray(orbit, dtype=float)
    one = dp5_step(f, x, p, h)
    two = dp5_step(f, dp5_step(f, x, p, h / 2), p, h / 2)
    scale = np.maximum(1.0, np.abs(x).max(axis=-1))
    return np.abs(one - two).max(axis=-1) / (1.0 - 2.0**-5) / scale


def mean_divergence(f: VectorField, orbit: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The time average of the divergence ``tr J`` of the vector field along each orbit
    ``orbit`` (N, n, D) (states equally spaced in time) with parameters ``p`` (N, P): what
    the Lyapunov exponents of a bounded orbit sum to (Liouville's formula)."""
    x = torch.as_tensor(np.asarray(orbit, dtype=float))
    params = torch.as_tensor(np.asarray(p, dtype=float)).unsqueeze(1).expand(-1, x.shape[1], -1)
    trace = torch.diagonal(jacobian(f, x, params), dim1=-2, dim2=-1).sum(-1)
    return trace.mean(dim=1).numpy()


def orbit_divergence(
    f: VectorField, x0: np.ndarray, p: np.ndarray, settings: SpectrumSettings, bound: float = np.inf
) -> np.ndarray:
    """The time-averaged divergence along the orbits from ``x0`` (N, D) with ``p`` (N, P)
    over the averaging period of ``settings``, sampled where :func:`lyapunov_spectrum`
    re-orthonormalises, by integrating the state alone (no tangent vectors); NaN for an
    orbit that leaves ``bound``."""
    x = np.asarray(x0, dtype=float)
    tau_steps = settings.qr_every
    n_transient = round(settings.transient / (settings.h * tau_steps))
    n_total = n_transient + round(settings.duration / (settings.h * tau_steps))
    kept = []
    with np.errstate(all="ignore"):
        for k in range(n_total):
            for _ in range(tau_steps):
                x = dp5_step(f, x, p, settings.h)
            x = np.where((np.abs(x).max(axis=-1, keepdims=True) < bound), x, np.nan)
            if k >= n_transient:
                kept.append(x)
    orbit = np.stack(kept, axis=1)
    bounded = np.isfinite(orbit).all(axis=(1, 2))
    out = np.full(len(x), np.nan)
    if bounded.any():
        out[bounded] = mean_divergence(f, orbit[bounded], np.asarray(p, dtype=float)[bounded])
    return out


def zero_tolerance(settings: SpectrumSettings) -> float:
    """Exponents with ``|lambda| <= 5 / T`` (``T`` the averaging duration) count as zero."""
    return ZERO_EXPONENT_SCALE / settings.duration


def _map_jacobian(
    g: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``g(x)`` and its Jacobian ``dg/dx`` (shape ``(..., D, D)``) for a map ``g`` that acts
    row-wise on states ``(..., D)`` (as a batched vector field or integrator step does).

    ``g`` runs once on ``D`` copies of each state; one reverse pass with the cotangent
    ``e_i`` on copy ``i`` yields row ``i`` of the Jacobian, so all ``D`` rows of every state
    in the batch come from a single backward call.
    """
    d = x.shape[-1]
    rows = x.detach().unsqueeze(-2).expand(*x.shape, d).clone().requires_grad_(True)
    with torch.enable_grad():
        out = g(rows)
        eye = torch.eye(d, dtype=x.dtype, device=x.device).expand_as(rows)
        (jac,) = torch.autograd.grad(out, rows, grad_outputs=eye)
    return out.detach()[..., 0, :], jac


def jacobian(f: VectorField, x: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """``J[..., i, j] = df_i / dx_j`` of the vector field at states ``x`` (..., D) with
    parameters ``p`` (..., P), by autograd."""
    return _map_jacobian(lambda rows: f(rows, p.unsqueeze(-2)), x)[1]


def flow_jacobian(
    f: VectorField, x: torch.Tensor, p: torch.Tensor, h: float, steps: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """The state after ``steps`` DP5 steps of ``h`` and the Jacobian ``M = dx_n / dx_0`` of
    that numerical flow map: DP5 applied to the tangent equation along the orbit."""
    pr = p.unsqueeze(-2)

    def flow(rows: torch.Tensor) -> torch.Tensor:
        for _ in range(steps):
            rows = dp5_step(f, rows, pr, h)
        return rows

    return _map_jacobian(flow, x)


@dataclass
class Spectrum:
    """Lyapunov spectra of a batch of orbits.

    ``exponents`` (N, D) in descending order and their block standard errors ``stderr``
    (NaN for an orbit that left the bound); ``window_mle`` (N,): the finite-time growth
    rate of the first frame vector over the first ``window`` time units given to
    :func:`lyapunov_spectrum` (the card gives the span of a test window; the frame starts at
    the identity, so it includes the alignment; NaN without a window);
    ``escape_time`` (N,): when the orbit left the bound (NaN if it never did); ``orbit``
    (N, n, D): the state at every re-orthonormalisation of the averaging period;
    ``tolerance``: the zero tolerance that applies to these exponents.
    """

    exponents: np.ndarray
    stderr: np.ndarray
    window_mle: np.ndarray
    escape_time: np.ndarray
    orbit: np.ndarray
    tolerance: float

    def regimes(self) -> list[str]:
        """The :func:`regime` of each orbit."""
        return [regime(e, se, self.tolerance) for e, se in zip(self.exponents, self.stderr, strict=True)]

    def subset(self, rows: slice) -> Spectrum:
        """The spectra of the orbits ``rows`` of the batch."""
        return Spectrum(
            exponents=self.exponents[rows],
            stderr=self.stderr[rows],
            window_mle=self.window_mle[rows],
            escape_time=self.escape_time[rows],
            orbit=self.orbit[rows],
            tolerance=self.tolerance,
        )


def lyapunov_spectrum(
    f: VectorField,
    x0: np.ndarray,
    p: np.ndarray,
    settings: SpectrumSettings,
    bound: float = np.inf,
    window: float | None = None,
) -> Spectrum:
    """The full Lyapunov spectrum of the orbits from ``x0`` (N, D) with parameters ``p``
    (N, P), by the QR method, all N orbits advanced together in float64.

    An orbit that becomes non-finite or reaches ``|x_i| >= bound`` (the system's amplitude
    bound, beyond which data generation rejects a trajectory) gets NaN exponents and its
    escape time; the other orbits of the batch are unaffected. ``window``: the span of the
    finite-time ``window_mle`` from the start (none: NaN).
    """
    x = torch.as_tensor(np.asarray(x0, dtype=float))
    params = torch.as_tensor(np.asarray(p, dtype=float))
    n, d = x.shape
    tau = settings.h * settings.qr_every
    n_transient = round(settings.transient / tau)
    n_total = n_transient + round(settings.duration / tau)
    frame = torch.eye(d, dtype=x.dtype).expand(n, d, d)
    logs = torch.empty(n, n_total, d, dtype=x.dtype)
    escape = torch.full((n,), float("nan"), dtype=x.dtype)
    orbit = []
    for k in range(n_total):
        x, m = flow_jacobian(f, x, params, settings.h, settings.qr_every)
        frame, r = torch.linalg.qr(m @ frame)
        logs[:, k] = torch.log(torch.diagonal(r, dim1=-2, dim2=-1).abs())
        outside = ~(torch.isfinite(x).all(-1) & (x.abs().amax(-1) < bound))
        escape = torch.where(outside & escape.isnan(), (k + 1) * tau, escape)
        if k >= n_transient:
            orbit.append(x)
    rates = logs.numpy() / tau
    averaged = rates[:, n_transient:]
    blocks = averaged[:, : averaged.shape[1] // settings.blocks * settings.blocks]
    block_means = blocks.reshape(n, settings.blocks, -1, d).mean(axis=2)
    exponents = averaged.mean(axis=1)
    stderr = block_means.std(axis=1, ddof=1) / np.sqrt(settings.blocks)
    escaped = ~np.isnan(escape.numpy())
    exponents[escaped] = np.nan
    stderr[escaped] = np.nan
    # Gram-Schmidt order is already descending up to finite-time noise between nearly equal
    # exponents (a focus's complex pair); sort so that index i is the i-th largest.
    order = np.argsort(-np.nan_to_num(exponents, nan=0.0), axis=1, kind="stable")
    return Spectrum(
        exponents=np.take_along_axis(exponents, order, axis=1),
        stderr=np.take_along_axis(stderr, order, axis=1),
        window_mle=np.full(n, np.nan) if window is None else rates[:, : round(window / tau), 0].mean(axis=1),
        escape_time=escape.numpy(),
        orbit=torch.stack(orbit, dim=1).numpy(),
        tolerance=zero_tolerance(settings),
    )


def kaplan_yorke_dimension(exponents: np.ndarray, tolerance: float = 0.0) -> float:
    """``D_KY = j + (lambda_1 + ... + lambda_j) / |lambda_{j+1}|``, with ``j`` the largest
    index whose partial sum is >= 0 (exponents sorted descending); 0 when ``lambda_1 < 0``
    and ``D`` when the whole sum is >= 0. Exponents within ``tolerance`` of 0 are taken as 0,
    so that a limit cycle whose zero exponent came out at -1e-4 has dimension 1, not 0.
    NaN for NaN exponents."""
    lam = np.sort(np.asarray(exponents, dtype=float))[::-1]
    if not np.all(np.isfinite(lam)):
        return float("nan")
    lam[np.abs(lam) <= tolerance] = 0.0
    partial = np.cumsum(lam)
    j = int(np.sum(partial >= 0))  # partial sums decrease once the exponents are negative
    if j == 0:
        return 0.0
    if j == len(lam):
        return float(len(lam))
    return j + float(partial[j - 1]) / abs(float(lam[j]))


def positive_count(exponents: np.ndarray, stderr: np.ndarray, tolerance: float) -> int:
    """How many exponents are positive: above the zero tolerance and above twice their
    standard error. A chaotic transient inside the averaging period inflates both the mean
    and the scatter of the blocks; a persistently positive exponent is positive in each."""
    lam, se = np.asarray(exponents), np.asarray(stderr)
    return int(np.sum((lam > tolerance) & (lam > 2.0 * se)))


def regime(exponents: np.ndarray, stderr: np.ndarray, tolerance: float) -> str:
    """The regime from the spectrum: ``hyperchaotic`` (>= 2 positive exponents in the sense
    of :func:`positive_count`), ``chaotic`` (one), ``periodic`` (none, and the largest
    exponent >= ``-tolerance``: a zero exponent; quasi-periodic tori land here too),
    ``fixed_point`` (all below ``-tolerance``), ``unbounded`` (NaN: the orbit left the
    amplitude bound)."""
    lam = np.asarray(exponents, dtype=float)
    if not np.all(np.isfinite(lam)):
        return "unbounded"
    n_positive = positive_count(lam, stderr, tolerance)
    if n_positive >= 2:
        return "hyperchaotic"
    if n_positive == 1:
        return "chaotic"
    return "periodic" if lam.max() >= -tolerance else "fixed_point"


def heuristic_class(label: str) -> str:
    """The data's heuristic class a spectrum label corresponds to: it has no hyperchaotic
    class, so a hyperchaotic orbit agrees with "chaotic"."""
    return "chaotic" if label == "hyperchaotic" else label


@dataclass
class Stiffness:
    """Stiffness along one trajectory from the eigenvalues ``mu`` of ``J(x(t))``.

    The stiffness ratio at a state is ``S(t) = max_i |Re mu_i| / min_i |Re mu_i|``, the
    minimum over eigenvalues with ``|Re mu_i| > 1e-9 rho(J)`` (a purely oscillatory mode has
    no rate); ``ratio_median`` and ``ratio_max`` are its median and maximum over the
    trajectory's samples (the maximum is set by the instants where a real part crosses 0).
    ``radius_median`` and ``radius_max`` are those of the spectral radius ``rho(J) =
    max_i |mu_i|``: ``rho dt >> 1`` is what makes an explicit step of ``dt`` unstable.
    """

    ratio_median: float
    ratio_max: float
    radius_median: float
    radius_max: float


def stiffness(f: VectorField, states: np.ndarray, p: np.ndarray) -> Stiffness:
    """:class:`Stiffness` of one trajectory ``states`` (L, D) with parameters ``p`` (P,)."""
    x = torch.as_tensor(np.asarray(states, dtype=float))
    params = torch.as_tensor(np.asarray(p, dtype=float)).expand(x.shape[0], -1)
    mu = torch.linalg.eigvals(jacobian(f, x, params))
    rate = mu.real.abs()
    radius = mu.abs().amax(dim=-1)
    nonzero = rate > ZERO_EIGENVALUE_FRACTION * radius.unsqueeze(-1)
    slowest = torch.where(nonzero, rate, torch.inf).amin(dim=-1)
    ratio = torch.where(nonzero.any(dim=-1), rate.amax(dim=-1) / slowest, torch.nan).numpy()
    return Stiffness(
        ratio_median=float(np.nanmedian(ratio)),
        ratio_max=float(np.nanmax(ratio)),
        radius_median=float(radius.median()),
        radius_max=float(radius.max()),
    )

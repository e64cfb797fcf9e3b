"""The EnKF analyses, batched over trials: the stochastic one (perturbed observations) and
the deterministic one (DEnKF, Sakov and Oke 2008).

Burgers, van Leeuwen and Evensen (1998); Evensen (2009), "Data Assimilation: the Ensemble
Kalman Filter"; paper eq. (enkf). Every member is pulled towards its own perturbed copy of
the observation with the Kalman gain built from the ensemble covariance. The observation
operator selects components of the ensemble vector: the first ``m`` (the state channels;
in the augmented filter the parameters follow them and are updated through their sample
cross-covariance with the state), or, under partial observation, the observed channels
only (the unobserved ones are updated through their cross-covariance too).

The DEnKF (Sakov and Oke 2008, "A deterministic formulation of the ensemble Kalman filter:
an alternative to ensemble square root filters") moves the mean by the Kalman update and
the anomalies by half the gain, A^a = A^f - K H A^f / 2, which matches the Kalman analysis
covariance to second order in the gain, with no perturbations to sample.
"""

from __future__ import annotations

import numpy as np


def perturbed_obs_analysis(
    ensemble: np.ndarray,
    y: np.ndarray,
    obs_std: np.ndarray,
    noise: np.ndarray,
    inflation: float = 1.0,
    regularisation: float = 0.0,
    observed: np.ndarray | None = None,
) -> np.ndarray:
    """One analysis of ``b`` trials at once; returns the analysis ensemble (b, N, n).

    ``ensemble`` (b, N, n) is the forecast ensemble E^f of N members, ``y`` (b, m) the
    observations of its first m components, ``obs_std`` (b, m) the observation noise std
    (R = diag(obs_std^2)), ``noise`` (b, N, m) standard-normal draws for the observation
    perturbations eta_i. The perturbations are centred over members (as DAPPER's
    'PertObs' does), so the analysis mean is exactly the Kalman update of the forecast
    mean with the sample covariance P^f. ``inflation`` multiplies the analysis anomalies
    (x^a_i <- mean^a + infl (x^a_i - mean^a)); ``regularisation`` adds eps I to P^f before
    the gain (the paper's eps_reg). ``observed`` (m,) names the components the m
    observations are of (partial observation); default the first m.
    """
    h, anomalies, gain_t = _gain(ensemble, y, obs_std, regularisation, observed)
    eta = noise * obs_std[:, None, :]
    eta -= eta.mean(axis=1, keepdims=True)
    innovations = y[:, None, :] + eta - ensemble[..., h]
    analysis = ensemble + innovations @ gain_t
    mean = analysis.mean(axis=1, keepdims=True)
    return mean + inflation * (analysis - mean)


def deterministic_analysis(
    ensemble: np.ndarray,
    y: np.ndarray,
    obs_std: np.ndarray,
    inflation: float = 1.0,
    regularisation: float = 0.0,
    observed: np.ndarray | None = None,
) -> np.ndarray:
    """The DEnKF analysis of ``b`` trials at once (the arguments as
    :func:`perturbed_obs_analysis`'s, no noise): the mean moved by K (y - H mean^f), the
    anomalies by -K H A^f / 2, then inflated."""
    h, anomalies, gain_t = _gain(ensemble, y, obs_std, regularisation, observed)
    mean_f = ensemble.mean(axis=1, keepdims=True)
    mean_a = mean_f + (y[:, None, :] - mean_f[..., h]) @ gain_t
    return mean_a + inflation * (anomalies - 0.5 * anomalies[..., h] @ gain_t)


def _gain(
    ensemble: np.ndarray,
    y: np.ndarray,
    obs_std: np.ndarray,
    regularisation: float,
    observed: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The observed components h, the forecast anomalies (b, N, n) and K^T (b, m, n), the
    transposed Kalman gain from the ensemble covariance (plus eps I)."""
    n_members, n_comp = ensemble.shape[1:]
    m = y.shape[-1]
    h = np.arange(m) if observed is None else np.asarray(observed)
    anomalies = ensemble - ensemble.mean(axis=1, keepdims=True)
    cov = np.einsum("bin,bik->bnk", anomalies, anomalies) / (n_members - 1)
    if regularisation:
        cov = cov + regularisation * np.eye(n_comp)
    innovation_cov = cov[:, h][:, :, h] + np.einsum("bi,ij->bij", obs_std**2, np.eye(m))
    # K^T = S^-1 H P^f since S and P^f are symmetric; H P^f is the observed rows of P^f.
    return h, anomalies, np.linalg.solve(innovation_cov, cov[:, h, :])

"""Observation protocols: which time indices are observed and how noisy the values are.

A protocol is named ``obs{percent}-noise{hundredths}``: ``obs10-noise05`` (the paper's
default) observes 10% of the time indices, all state channels, with Gaussian noise of
standard deviation 0.05 in normalised [-1, 1] units. Any density and noise level can be
asked for by name (the paper's sparsity and noise sweeps: ``obs5-noise05``,
``obs10-noise10`` ...).
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass

import numpy as np

from pidm_bench.data.normalisation import Normalisation
from pidm_bench.errors import UnknownNameError

DEFAULT_PROTOCOL = "obs10-noise05"
_PATTERN = re.compile(r"^obs(\d{1,3})-noise(\d{2,3})$")


@dataclass(frozen=True)
class Protocol:
    """Observed share of time indices (without replacement, uniform) and noise std in
    normalised units."""

    name: str
    density: float
    noise_std: float

    def observation_seed(self, split_seed: int, index: int) -> int:
        """The frozen seed of trial ``index``'s mask and noise: a function of the split
        seed, the trial and the protocol, so protocols draw independently."""
        key = zlib.crc32(self.name.encode())
        return int(np.random.SeedSequence([split_seed, index, key]).generate_state(1)[0])

    def observe(
        self, states: np.ndarray, normalisation: Normalisation, seed: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Draw the mask and noisy observations of one trajectory ``states`` (L, D).

        Returns ``mask`` (L,) bool, and observations in normalised and physical units
        (L, D), NaN where unobserved.
        """
        rng = np.random.default_rng(seed)
        n_steps, n_channels = states.shape
        n_obs = max(1, int(round(self.density * n_steps)))
        observed = np.sort(rng.choice(n_steps, size=n_obs, replace=False))
        mask = np.zeros(n_steps, dtype=bool)
        mask[observed] = True
        y_norm = np.full(states.shape, np.nan)
        noise = rng.normal(0.0, self.noise_std, size=(n_obs, n_channels))
        y_norm[observed] = normalisation.normalise_states(states[observed]) + noise
        y_phys = np.full(states.shape, np.nan)
        y_phys[observed] = normalisation.denormalise_states(y_norm[observed])
        return mask, y_norm, y_phys

    def physical_noise_std(self, normalisation: Normalisation) -> np.ndarray:
        """Noise std per state channel in physical units (0.025 x range for sigma 0.05)."""
        return self.noise_std * normalisation.state_scale


def get_protocol(name: str) -> Protocol:
    """Parse a protocol name; a malformed one is a one-line error showing the form."""
    match = _PATTERN.match(name)
    if not match or not 0 < int(match.group(1)) <= 100:
        raise UnknownNameError(
            "protocol", name, [DEFAULT_PROTOCOL, "obs{1..100}-noise{NN} e.g. obs5-noise10"]
        )
    return Protocol(name, int(match.group(1)) / 100.0, int(match.group(2)) / 100.0)

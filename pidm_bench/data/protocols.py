"""Observation protocols: which times are observed, which channels, and how noisy.

A protocol is named ``obs{percent}-noise{hundredths}[-partial|-irregular]``:

* ``obs10-noise05`` (the paper's, frozen in the test files) observes 10% of the time steps,
  drawn uniformly without replacement, every state channel, with Gaussian noise of standard
  deviation 0.05 in normalised [-1, 1] units; any density and noise level can be named
  (``obs2-noise20`` ...);
* ``-partial`` observes only the system's ``partial_channels`` at those steps (Lorenz-63 and
  Rabinovich-Fabrikant x; Rossler x and y; Hyper5D x1 and x2; Lorenz-96 every other
  variable);
* ``-irregular`` observes every channel at the event times of a Poisson process of the same
  mean density (rate = density / dt) anywhere in the window, not on the sample grid; the
  values are the exact truth at those times (integrated from the preceding frozen sample
  with the system's solver) plus the noise.

The grids of ``pidm-bench sweep`` are named in ``GRIDS``. Every protocol draws from its own
seeds (the split seed, the trial and the protocol's name), so protocols are independent and
each is the same for every method and run.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass

import numpy as np

from pidm_bench.core.errors import UnknownNameError
from pidm_bench.data.normalisation import Normalisation

DEFAULT_PROTOCOL = "obs10-noise05"
_PATTERN = re.compile(r"^obs(\d{1,3})-noise(\d{2,3})(?:-(partial|irregular))?$")

GRIDS: dict[str, list[str]] = {
    "sparsity-noise": [f"obs{d}-noise{n:02d}" for d in (2, 5, 10, 20) for n in (1, 5, 10, 20)],
    "partial": ["obs10-noise05-partial"],
    "irregular": ["obs10-noise05-irregular"],
}
GRIDS["all"] = [p for grid in ("sparsity-noise", "partial", "irregular") for p in GRIDS[grid]]
# the ID trials every protocol of a grid is run on (``pidm-bench sweep``'s default) and
# rendered from (the first ones, so every point of the grid compares methods paired)
GRID_TRIALS = 10


@dataclass(frozen=True)
class Protocol:
    """Observed share of the time steps (or mean density of observation times), noise std
    in normalised units, and the kind: ``full`` (every channel on the grid), ``partial``
    (some channels on the grid) or ``irregular`` (every channel at off-grid times)."""

    name: str
    density: float
    noise_std: float
    kind: str = "full"

    def observation_seed(self, split_seed: int, index: int) -> int:
        """The frozen seed of trial ``index``'s mask and noise: a function of the split
        seed, the trial and the protocol, so protocols draw independently."""
        key = zlib.crc32(self.name.encode())
        return int(np.random.SeedSequence([split_seed, index, key]).generate_state(1)[0])

    def channels(self, state_dim: int, partial_channels: tuple[int, ...]) -> np.ndarray:
        """(D,) bool: the state channels this protocol observes."""
        observed = np.ones(state_dim, dtype=bool)
        if self.kind == "partial":
            observed[:] = False
            observed[list(partial_channels)] = True
        return observed

    def observe(
        self, states: np.ndarray, normalisation: Normalisation, seed: int, channels: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Draw the mask and noisy observations of one trajectory ``states`` (L, D) on the
        sample grid. Returns ``mask`` (L,) bool and observations in normalised and physical
        units (L, D), NaN where unobserved (and in the channels ``channels`` leaves out)."""
        rng = np.random.default_rng(seed)
        n_steps, n_channels = states.shape
        n_obs = max(1, int(round(self.density * n_steps)))
        observed = np.sort(rng.choice(n_steps, size=n_obs, replace=False))
        mask = np.zeros(n_steps, dtype=bool)
        mask[observed] = True
        y_norm = np.full(states.shape, np.nan)
        noise = rng.normal(0.0, self.noise_std, size=(n_obs, n_channels))
        y_norm[observed] = normalisation.normalise_states(states[observed]) + noise
        if channels is not None:
            y_norm[:, ~channels] = np.nan
        y_phys = np.full(states.shape, np.nan)
        y_phys[observed] = normalisation.denormalise_states(y_norm[observed])
        return mask, y_norm, y_phys

    def observation_times(self, times: np.ndarray, seed: int) -> np.ndarray:
        """The event times of a Poisson process of rate density / dt over the window of
        ``times`` (sorted; at least one)."""
        rng = np.random.default_rng(seed)
        dt = float(times[1] - times[0])
        span = float(times[-1] - times[0])
        count = max(1, int(rng.poisson(self.density * span / dt)))
        return np.sort(rng.uniform(times[0], times[-1], size=count))

    def physical_noise_std(self, normalisation: Normalisation) -> np.ndarray:
        """Noise std per state channel in physical units (0.025 x range for sigma 0.05)."""
        return self.noise_std * normalisation.state_scale

    def describe(self) -> str:
        """What the protocol observes, in one line (``pidm-bench protocols``)."""
        where = {
            "full": f"{self.density:.0%} of the time steps, every channel",
            "partial": f"{self.density:.0%} of the time steps, the system's partial channels only",
            "irregular": f"Poisson-distributed times off the grid at {self.density:.0%} mean density, every "
            "channel",
        }[self.kind]
        return f"{where}; Gaussian noise std {self.noise_std:g} (normalised units)"


def get_protocol(name: str) -> Protocol:
    """Parse a protocol name; a malformed one is a one-line error showing the form."""
    match = _PATTERN.match(name)
    if not match or not 0 < int(match.group(1)) <= 100:
        raise UnknownNameError(
            "protocol",
            name,
            [DEFAULT_PROTOCOL, "obs{1..100}-noise{NN}[-partial|-irregular] e.g. obs5-noise10"],
        )
    return Protocol(name, int(match.group(1)) / 100.0, int(match.group(2)) / 100.0, match.group(3) or "full")

"""The one interface every method implements, built-in or plugin.

A method is fitted once per system (``fit``, possibly a no-op) and then reconstructs
batches of test trials from their observations alone (``reconstruct``). The batch it
receives carries no ground truth; a method that declares ``oracle`` is also handed the
true parameters, and is marked as an oracle wherever its results are shown.

Writing a method::

    class MyMethod(Method):
        name = "my-method"
        capabilities = Capabilities(estimates_parameters=True)
        profiles = {"smoke": {...}, "cpu": {...}, "paper": {...}}

        def reconstruct(self, batch):
            ...
            return Reconstruction(states=..., params=...)

and register it in the ``pidm_bench.methods`` entry-point group (see examples/).
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

if TYPE_CHECKING:  # annotations only: the interface names the types of the layers above
    from pidm_bench.data.normalisation import Normalisation
    from pidm_bench.systems import System

PROFILES = ("smoke", "cpu", "paper")
DEFAULT_PROFILE = "cpu"


@dataclass(frozen=True)
class Capabilities:
    """What a method declares about itself; the conformance check holds it to this.

    * ``estimates_parameters``: returns parameter estimates (scored by MAPE).
    * ``probabilistic``: returns samples beside the point estimate.
    * ``oracle``: needs the true parameters (handed over in ``ObservationBatch.true_params``).
    * ``needs_torch``: imports torch (listing the method never does).
    * ``trainable``: ``fit`` learns something worth caching (``save``/``load`` implemented).
    * ``partial_observation``: handles a batch whose ``channels`` leave some state channels
      unobserved (protocols ``*-partial``); a method without it is not run on them.
    * ``irregular_times``: uses observations off the sample grid (``obs_times``; protocols
      ``*-irregular``); a method without it is not run on them.
    """

    estimates_parameters: bool = False
    probabilistic: bool = False
    oracle: bool = False
    needs_torch: bool = False
    trainable: bool = False
    partial_observation: bool = False
    irregular_times: bool = False

    def supports(self, protocol_kind: str) -> bool:
        """Whether a method with these capabilities runs on protocols of ``protocol_kind``
        ('full', 'partial' or 'irregular')."""
        return {"full": True, "partial": self.partial_observation, "irregular": self.irregular_times}[
            protocol_kind
        ]

    def labels(self) -> list[str]:
        return [k.replace("_", "-") for k, v in vars(self).items() if v]


@dataclass
class ObservationBatch:
    """What a method sees of B test trials: observations, never the true trajectory.

    ``mask`` (B, L) marks the observed time indices; ``y`` (B, L, D) holds the noisy
    observations in physical units and ``y_norm`` the same in normalised units (NaN where
    unobserved); ``noise_std`` (D,) is the observation noise std in physical units and
    ``noise_std_norm`` in normalised units; ``times`` (L,) are the sample times (spacing
    ``dt``). ``seeds`` (B,) are per-trial seeds for the method's own randomness, so a
    trial's result does not depend on which other trials share its batch.
    ``true_params`` (B, P) is set only for methods that declare ``oracle``.

    Beyond the paper's protocol: ``channels`` (D,) bool marks the observed state channels
    (None: all; an unobserved channel is NaN in ``y`` everywhere); with off-grid times the
    grid fields observe nothing and ``obs_times`` (B, K) holds each trial's observation
    times with ``obs_y`` / ``obs_y_norm`` (B, K, D) the observations there, NaN-padded.
    """

    system: System
    times: np.ndarray
    mask: np.ndarray
    y: np.ndarray
    y_norm: np.ndarray
    noise_std: np.ndarray
    noise_std_norm: float
    normalisation: Normalisation
    seeds: np.ndarray
    true_params: np.ndarray | None = None
    channels: np.ndarray | None = None
    obs_times: np.ndarray | None = None
    obs_y: np.ndarray | None = None
    obs_y_norm: np.ndarray | None = None

    @property
    def dt(self) -> float:
        return float(self.times[1] - self.times[0])

    def subset(self, indices: list[int]) -> ObservationBatch:
        """The same observations for trials ``indices`` only (seeds travel with their trials)."""
        idx = np.asarray(indices, dtype=int)
        return ObservationBatch(
            system=self.system,
            times=self.times,
            mask=self.mask[idx],
            y=self.y[idx],
            y_norm=self.y_norm[idx],
            noise_std=self.noise_std,
            noise_std_norm=self.noise_std_norm,
            normalisation=self.normalisation,
            seeds=self.seeds[idx],
            true_params=None if self.true_params is None else self.true_params[idx],
            channels=self.channels,
            obs_times=None if self.obs_times is None else self.obs_times[idx],
            obs_y=None if self.obs_y is None else self.obs_y[idx],
            obs_y_norm=None if self.obs_y_norm is None else self.obs_y_norm[idx],
        )

    def __len__(self) -> int:
        return len(self.mask)


@dataclass
class Reconstruction:
    """What a method returns for a batch.

    ``states`` (B, L, D) in physical units; ``params`` (B, P) for methods that estimate
    parameters; ``samples`` (B, S, L, D) for probabilistic methods; ``diagnostics`` one
    dict per trial of method-specific counts (fallbacks, reset members ...), recorded with
    the trial's result.
    """

    states: np.ndarray
    params: np.ndarray | None = None
    samples: np.ndarray | None = None
    diagnostics: list[dict[str, Any]] | None = None


@dataclass
class TrainingData:
    """Lazy access to a system's training and validation splits for ``fit``.

    ``load(split, n)`` returns the first ``n`` trajectories of 'train' or 'val' as a
    ``pidm_bench.data.TrainingSet``; what was loaded is remembered for provenance.
    ``monitor`` (None outside tuning) is called by a learned method's training loop after
    each epoch with the epoch and its validation loss; the tuner's monitor stops a trial
    that falls behind or overruns its budget by raising.
    """

    system: System
    normalisation: Normalisation
    loader: Callable[[str, int | None], Any]
    loaded: dict[str, str] = field(default_factory=dict)
    monitor: Callable[[int, float], None] | None = None

    def load(self, split: str = "train", n: int | None = None) -> Any:
        data = self.loader(split, n)
        self.loaded[f"{split}[:{len(data)}]"] = data.data_hash
        return data


def _typed_like(method: str, key: str, value: Any, default: Any) -> Any:
    """``value`` checked against the type of the profile's ``default`` (None takes anything;
    an int stands for a float; a list for a tuple)."""
    import json

    from pidm_bench.core.errors import ConfigError

    if default is None or value is None:
        return value
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    expected: tuple[type, ...] = (list, tuple) if isinstance(default, (list, tuple)) else (type(default),)
    if not isinstance(value, expected) or isinstance(value, bool) != isinstance(default, bool):
        kind = type(default).__name__
        raise ConfigError(
            f"--set {key}={json.dumps(value)}: {method}'s {key} takes a value of type {kind} "
            f"(profile value {json.dumps(default)}); e.g. --set {key}={json.dumps(default)}"
        )
    return value


class Method(ABC):
    """Base class of every method. Subclasses set the class attributes and ``reconstruct``.

    ``profiles`` maps each profile ('smoke', 'cpu', 'paper') to the default
    configuration; a configuration may hold a ``per_system`` table whose entry for the
    system being run overrides the shared values (e.g. EnKF sub-steps on the stiff system).
    """

    name: ClassVar[str] = ""
    version: ClassVar[str] = "1"
    capabilities: ClassVar[Capabilities] = Capabilities()
    profiles: ClassVar[dict[str, dict[str, Any]]] = {p: {} for p in PROFILES}
    # settings that only ``reconstruct`` reads (number of samples, window stride): left out
    # of ``fit_identity``, so changing one reuses the trained model instead of retraining
    sampling_keys: ClassVar[frozenset[str]] = frozenset()
    # what ``pidm-bench tune`` searches: configuration keys of the cpu profile mapped to
    # ``pidm_bench.core.search_space`` specs (FloatRange, IntRange, Choice), with an optional
    # ``per_system`` table like the profiles'; empty: the method is not tuned
    search_space: ClassVar[dict[str, Any]] = {}

    def __init__(self, system: System, config: dict[str, Any] | None = None, device: str = "cpu") -> None:
        self.system = system
        self.config = dict(config) if config is not None else self.default_config("cpu", system)
        self.device = device
        # whether the run shows progress (``--quiet`` sets it False): a method's own progress
        # bars follow it. Set by the runner, not a setting, so it never changes a result's
        # identity or a cached model.
        self.progress = True

    @classmethod
    def default_config(cls, profile: str, system: System | None = None) -> dict[str, Any]:
        """The configuration of ``profile`` with the system's ``per_system`` overrides applied."""
        from pidm_bench.core.errors import UnknownNameError

        if profile not in cls.profiles:
            raise UnknownNameError("profile", profile, list(cls.profiles))
        config = copy.deepcopy(cls.profiles[profile])
        overrides = config.pop("per_system", {})
        if system is not None:
            config.update(overrides.get(system.name, {}))
        return config

    @classmethod
    def setting_keys(cls, profile: str) -> list[str]:
        """Every setting ``--set`` may change at ``profile``: the profile's keys and those of
        its ``per_system`` tables."""
        config = cls.profiles.get(profile, {})
        keys = {k for k in config if k != "per_system"}
        for overrides in config.get("per_system", {}).values():
            keys.update(overrides)
        return sorted(keys)

    @classmethod
    def configure(
        cls, profile: str, system: System | None = None, overrides: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """``default_config(profile, system)`` updated by ``overrides`` (``--set``). A key the
        profile does not have, or a value whose type differs from the profile's, is a
        ConfigError naming the valid keys or the expected type. A whole number given for a
        setting whose default is a float becomes that float, so ``--set dropout=0`` names
        the same configuration, and the same cached model, as a profile's ``0.0``."""
        from pidm_bench.core.errors import ConfigError

        config = cls.default_config(profile, system)
        valid = cls.setting_keys(profile)
        for key, value in (overrides or {}).items():
            if key not in valid:
                raise ConfigError(
                    f"{cls.name} has no setting {key!r} at the {profile} profile; "
                    f"valid settings: {', '.join(valid) or '(none)'}"
                )
            config[key] = _typed_like(cls.name, key, value, config.get(key))
        return config

    def fit_identity(self) -> dict[str, Any]:
        """What determines the fitted state: the runner caches trained models under a hash
        of this plus the training data hash. Methods whose variants share one trained model
        (PIDM-DP and its ablations) return only the training part of the configuration."""
        config = {k: v for k, v in self.config.items() if k not in self.sampling_keys}
        return {"method": self.name, "version": self.version, "config": config}

    def fit(self, data: TrainingData) -> dict[str, Any]:
        """Learn from the training split; returns a dict of training facts (epochs, losses)."""
        return {}

    def parameter_count(self) -> int | None:
        """How many learned numbers the fitted method holds (network weights, readout
        coefficients), for the cost table; None where the method does not say."""
        return None

    def save(self, directory: Path) -> None:
        """Write what ``fit`` learned into ``directory`` (trainable methods)."""

    def load(self, directory: Path) -> None:
        """Restore what ``save`` wrote (trainable methods)."""

    @abstractmethod
    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        """Reconstruct every trial of ``batch`` from its observations."""

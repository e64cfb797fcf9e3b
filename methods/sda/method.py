"""``sda``: score-based data assimilation (Rozet and Louppe 2023, "Score-based Data
Assimilation", NeurIPS), the strongest published diffusion approach to this task: a local
score network trained by denoising score matching on short windows of the training
trajectories, composed over the whole trajectory, and posterior samples drawn with the
observations' likelihood score and predictor-corrector Langevin steps. It has no physics
and estimates no parameters: a learned prior and the data, nothing else.

Sources: the paper and the reference repository francois-rozet/sda (experiments/lorenz:
``LOCAL_CONFIG`` and ``eval.py``; facts in shared/reference/wave3_reference_facts.md): a
Markov blanket of order k = 2 (windows of 5 states), time embedding 32, a ResMLP of 5
blocks of 256 features with SiLU, AdamW lr 1e-3 with weight decay 1e-3 and a linearly
decaying rate, batch 64, one random window per training trajectory per epoch for 4096
epochs; the cosine VP schedule with eta 1e-3; posterior sampling in 256 steps with the
Gaussian likelihood score at gamma 3e-2 and Langevin corrections of amplitude tau 0.25 (the
reference evaluates 0 to 16 corrections; ``paper`` takes 1). The ``paper`` profile is that
configuration, with 100 samples for the point estimate (the reference draws 1024 to
measure distances between posteriors; the point estimate here, as CSDI's, takes 100).

Our choices, for this benchmark:

* Per-feature standardisation fitted on the training split (the reference standardises its
  Lorenz states by fixed constants), so one network size suits every system.
* The observation noise std in the likelihood is the protocol's, in standardised units;
  an entry enters the likelihood where its step is observed and its value finite, so
  partial observation needs nothing more.
* The point estimate is the mean of the samples (the posterior mean minimises the expected
  squared error; the samples are returned for the probabilistic scores).
* Optimisation uses the shared AdamW loop with cosine decay and keeps the epoch of lowest
  validation loss (the reference: linear decay, the last epoch). An epoch draws
  ``windows_per_traj`` random windows from each training trajectory.
* The ``cpu`` profile is the best in-cap trial of the Lorenz-63 study every learned method
  gets (docs/tuning.md; leaderboard/tuning/sda-lorenz63.json).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction, TrainingData
from pidm_bench.core.search_space import Choice, FloatRange, IntRange
from pidm_bench.methods.common.network_state import OneNetworkState

if TYPE_CHECKING:
    import torch

_REFERENCE: dict[str, Any] = {
    "order": 2,
    "embedding": 32,
    "width": 256,
    "depth": 5,
    "lr": 1e-3,
    "weight_decay": 1e-3,
    "batch_size": 64,
    "windows_per_traj": 1,
    "eta": 1e-3,
    "steps": 256,
    "corrections": 1,
    "tau": 0.25,
    "gamma": 3e-2,
    "seed": 0,
    # trajectories per sampling pass: bounds the memory of the likelihood's backward pass
    "chunk": 32,
}

# What ``pidm-bench tune`` searches (docs/tuning.md): optimiser, budget, network size and
# Markov order, and the sampler's cost (steps, corrections, samples), which the 2 CPU-s
# reconstruction cap binds: every evaluation runs the kernel, with its gradient, on all
# L - 2k windows of every sample.
SEARCH_SPACE: dict[str, Any] = {
    "lr": FloatRange(2e-4, 5e-3, log=True),
    "order": IntRange(1, 4),
    "width": Choice([32, 64, 128, 256]),
    "depth": IntRange(2, 5),
    "epochs": IntRange(5, 40, step=5),
    "windows_per_traj": Choice([4, 16, 64]),
    "batch_size": Choice([64, 128, 256]),
    "steps": Choice([32, 64, 128, 256]),
    "corrections": IntRange(0, 2),
    "gamma": FloatRange(1e-3, 1e-1, log=True),
    "n_samples": IntRange(1, 8),
}


class SDA(OneNetworkState, Method):
    """Score-based data assimilation; returns the posterior samples and their mean."""

    name = "sda"
    network_attribute = "score"
    version = "1"
    # partial observation: the likelihood counts the observed entries only
    capabilities = Capabilities(
        probabilistic=True, needs_torch=True, trainable=True, partial_observation=True
    )
    sampling_keys = frozenset({"n_samples", "steps", "corrections", "tau", "gamma", "chunk"})
    search_space = SEARCH_SPACE
    profiles = {
        "smoke": {
            **_REFERENCE,
            "order": 1,
            "embedding": 8,
            "width": 32,
            "depth": 2,
            "windows_per_traj": 64,
            "batch_size": 64,
            # fewer steps diverge from a network this little trained (the exponential
            # predictor multiplies its error by mu(t - dt) / mu(t), 16 at the first of 16)
            "steps": 64,
            "corrections": 0,
            "n_samples": 2,
            "n_train": 16,
            "n_val": 4,
            "lr": 3e-3,
            "epochs": 20,
            "patience": 20,
            "max_seconds": 30.0,
        },
        # the best in-cap trial of the Lorenz-63 study (docs/tuning.md; leaderboard/tuning/
        # sda-lorenz63.json: trial 14, validation score 6.86, 48 CPU-s of training, 1.04
        # CPU-s per reconstruction), carried to the other systems
        "cpu": {
            **_REFERENCE,
            "lr": 1.97e-3,
            "order": 4,
            "width": 128,
            "depth": 3,
            "epochs": 30,
            "windows_per_traj": 64,
            "batch_size": 128,
            "steps": 32,
            "corrections": 0,
            "gamma": 2.67e-2,
            "n_samples": 4,
            "n_train": 900,
            "n_val": 20,
            "patience": 40,
            "max_seconds": None,
        },
        "paper": {
            **_REFERENCE,
            "n_samples": 100,
            "n_train": 900,
            "n_val": 100,
            "epochs": 4096,
            "patience": 4096,
            "max_seconds": None,
        },
    }

    def __init__(self, system: Any, config: dict[str, Any] | None = None, device: str = "cpu") -> None:
        from pidm_bench.methods.common.torch_utils import seeded
        from pidm_bench.methods.sda.network import LocalScore
        from pidm_bench.methods.sda.posterior import CosineVP

        super().__init__(system, config, device)
        c = self.config
        self.score = seeded(
            c["seed"],
            lambda: LocalScore(system.state_dim, c["order"], c["embedding"], c["width"], c["depth"]),
        ).to(device)
        self.schedule = CosineVP(c["eta"])

    def _standardise(self, x_norm: np.ndarray) -> torch.Tensor:
        """(..., D) normalised -> standardised float32 tensor."""
        import torch

        x = torch.as_tensor(x_norm, dtype=torch.float32, device=self.device)
        return (x - self.score.feature_mean) / self.score.feature_std

    def _loss(self, batch: tuple[torch.Tensor, int]) -> torch.Tensor:
        from pidm_bench.methods.common.torch_utils import torch_generator
        from pidm_bench.methods.sda.posterior import denoising_loss

        windows, seed = batch
        return denoising_loss(self.score, self.schedule, windows, torch_generator(seed, self.device))

    def fit(self, data: TrainingData) -> dict[str, Any]:
        from pidm_bench.methods.common.windows import fit_on_windows

        return fit_on_windows(
            network=self.score,
            config=self.config,
            data=data,
            window=self.score.window,
            val_windows_per_traj=16,
            standardise=self._standardise,
            loss=self._loss,
            desc=f"sda {self.system.name}",
            progress=self.progress,
        )

    def _sample(self, values: torch.Tensor, mask: torch.Tensor, std: torch.Tensor, seeds: np.ndarray):
        """Posterior samples (B, S, L, D) in standardised units for B trials, ``chunk``
        trajectories at a time; trial b's noise comes from its own generator, so its samples
        do not depend on the batch."""
        import torch

        from pidm_bench.methods.common.torch_utils import torch_generator
        from pidm_bench.methods.sda.posterior import GaussianObservations, sample_posterior

        c = self.config
        b, length, d = values.shape
        n = c["n_samples"]
        gens = [torch_generator(s, self.device) for s in seeds]
        group = max(1, c["chunk"] // n)
        out = []
        for g0 in range(0, b, group):
            trials = range(g0, min(b, g0 + group))
            observations = GaussianObservations(
                values=values[list(trials)].repeat_interleave(n, dim=0),
                mask=mask[list(trials)].repeat_interleave(n, dim=0),
                std=std,
                gamma=c["gamma"],
            )

            def draw(trials=trials):
                return torch.cat(
                    [torch.randn((n, length, d), generator=gens[i], device=self.device) for i in trials]
                )

            x = sample_posterior(
                self.score, self.schedule, observations, draw, c["steps"], c["corrections"], c["tau"]
            )
            out.append(x.reshape(len(trials), n, length, d))
        return torch.cat(out)

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        import torch

        self.score.eval()
        observed = batch.mask[:, :, None] & np.isfinite(batch.y_norm)
        values = self._standardise(np.where(observed, batch.y_norm, 0.0))
        mask = torch.as_tensor(observed, dtype=torch.float32, device=self.device)
        std = torch.as_tensor(batch.noise_std_norm, dtype=torch.float32) / self.score.feature_std
        with torch.no_grad():
            x = self._sample(values * mask, mask, std, batch.seeds)
        x = x * self.score.feature_std + self.score.feature_mean  # (B, S, L, D) normalised
        samples = batch.normalisation.denormalise_states(x.cpu().double().numpy())
        return Reconstruction(states=samples.mean(axis=1), samples=samples.astype(np.float32))

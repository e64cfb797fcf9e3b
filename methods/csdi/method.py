"""``csdi``: conditional score-based diffusion imputation (Tashiro et al. 2021), trained on
the system's training trajectories and conditioned on a trial's observations.

Sources: the paper (NeurIPS 2021) and the reference repository ermongroup/CSDI
(config/base.yaml; facts in shared/reference/baseline_sources.md): 4 residual layers,
64 channels, 8 heads, step embedding 128, time embedding 128, feature embedding 16,
T = 50 steps of the "quad" schedule from 1e-4 to 0.5, 200 epochs, batch 16, lr 1e-3 with
weight decay 1e-6, the "random" target strategy, per-feature standardisation, the median
of 100 samples as the point estimate. The ``paper`` profile is that configuration.

Our choices, for this data:

* The training split is complete and clean, so every entry counts as observed; the
  "random" strategy then hides a uniform share of the entries of each training window as
  targets. The conditioning values carry Gaussian noise of the benchmark protocol's std
  (0.05 normalised, in standardised units), the targets are clean: the model learns to
  denoise and impute as a test trial requires. ``protocol_share`` > 0 instead draws that
  share of the training masks from the benchmark's pattern (whole time steps at 10%), the
  analogue of the reference's "mix" strategy with historical masks (0 in the reference's
  configuration and the ``paper`` profile, 1.0 in ``cpu``).
* Sequences of L = 1000 steps are imputed in overlapping windows of ``window`` steps
  (stride ``stride``), each time index taken from the window whose centre is nearest, as
  the reference imputes long series (PM2.5) in fixed-length windows; training uses random
  windows of the same length. The ``paper`` profile uses one window of 1000 steps.
* Optimisation uses the shared AdamW loop with cosine decay (the reference: Adam with
  x0.1 steps at 75% and 90% of training) and keeps the epoch of lowest validation loss.
* ``cpu`` reductions (2 CPU cores): 32 channels, time embedding 32, windows of 100 steps
  without overlap, 9 samples (Hyper5D 5, Lorenz-96 2: what keeps a system's 60 test trials
  near 40 minutes of one core), 40 epochs (fewer for the 5- and
  20-dimensional systems, whose epochs cost more) and no dropout in the transformers; layers,
  heads, schedule, steps and feature embedding are the reference's. Dropout (torch's 0.1 in
  the reference) costs half of a CPU training step (the random masks over the attention
  weights, and it rules out the fused attention kernel) and only slows an under-trained
  network further.

How the ``cpu`` budget was chosen, on Rossler validation trials val[20:28] only
(``benchmarks/tune_on_validation.py --methods csdi``; linear interpolation 1.87 there):
RMSE 5.06 with 2 layers and 15 epochs (the previous profile, validation loss 0.168), 4.51
with 4 layers, 2.74 at 45 epochs, 2.44 with 2 layers, 60 epochs and no dropout (8 min on one
core, loss 0.038), **2.33 with 4 layers, 40 epochs and no dropout** (10 min, loss 0.025, this
profile), 2.22 with half the training masks in the benchmark's pattern (``protocol_share``
0.5; within the trials' spread, so the reference's "random" strategy stays). Every increase
in training lowered the error there. Lorenz-63 does not follow: its best validation loss
stays at 0.14 (Rossler 0.025), RMSE 7.25 on val[20:28] against linear interpolation's 5.60,
and windows of 50 steps change nothing (7.23); the network has not learnt to use the
observations next to a gap there (``benchmarks/error_by_gap.py --system lorenz63``).
On the same Lorenz-63 trials, two changes each helped and together tie linear
interpolation: 9 samples instead of 3 (6.31), every training mask in the benchmark's
pattern (``protocol_share`` 1.0: 6.22, validation loss 0.173) and both (5.58 against
5.60). Nine samples triple the reconstruction time (about 38 s per trial on one core, 40
minutes per system for the 60 test trials).
Overlapping windows (``stride`` 50, each index from the window it is most central in) do
not help: 7.25 with the profile's network, 6.26 with the ``protocol_share`` 1.0 one, at
twice the sampling time; so the error is not at the windows' edges. Trial by trial that
network is 0.3-1.3 above linear interpolation on all eight (1.4-1.9 where linear
interpolation has 1.1-1.3, 9.8-12.5 where it has 8.4-11.6): it is uniformly behind, not
failing on a few trials.
``protocol_share`` 1.0 on the other systems, val[20:28], 3 samples (profile; linear
interpolation): Rossler 2.15 (2.33; 1.87), Hyper5D 28.35 (28.23; 25.29), Rabinovich-Fabrikant
0.430 (0.527, lower on all 8 trials; 0.316), Lorenz-96 4.74 (not rerun; 3.04). It lowers
the error by 8-18% on Lorenz-63, Rossler and Rabinovich-Fabrikant, not on Hyper5D, and
never reaches linear interpolation with 3 samples: at this budget (about 10 minutes of one
core, 40 epochs of one window per trajectory) the network is what holds CSDI back most.
The ``cpu`` profile takes both changes, ``protocol_share`` 1.0 on every system (Hyper5D ties,
so one setting for all) and 9 samples, fewer where a sample costs more (Hyper5D, Lorenz-96):
the squared error of the median of n posterior samples is about (1 + pi / (2 n)) times the
posterior variance, so 9 samples instead of 3 should lower the RMSE by about 12% (13%
measured on Lorenz-63). With this profile's network the Lorenz-63 error still barely
depends on the distance to the nearest observation (``benchmarks/error_by_gap.py --system
lorenz63 --trials 4``, val[50:54]): 7.05 one step from an observation, where linear
interpolation has 3.17 and PIDM-DP 1.09, and 7.70 at 4-7 steps, where linear interpolation
has 9.28. It wins far from the observations and
loses next to them: its samples are not yet pinned to the observations they neighbour.

At observed entries the reconstruction (and every sample) is the observation itself, as
imputation keeps what is observed; elsewhere the point estimate is the per-entry median of
the samples.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction, TrainingData
from pidm_bench.core.search_space import Choice, FloatRange, IntRange
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, get_protocol
from pidm_bench.methods.common.network_state import OneNetworkState

if TYPE_CHECKING:
    import torch

_REFERENCE = {
    "layers": 4,
    "channels": 64,
    "heads": 8,
    "dropout": 0.1,
    "step_emb": 128,
    "time_emb": 128,
    "feature_emb": 16,
    "steps": 50,
    "beta_start": 1e-4,
    "beta_end": 0.5,
    "lr": 1e-3,
    "weight_decay": 1e-6,
    "batch_size": 16,
    "protocol_share": 0.0,
    "seed": 0,
    "chunk_tokens": 200_000,
    "sample_steps": None,  # every one of the T steps, the reference's ancestral sampler
}

# What ``pidm-bench tune`` searches (docs/tuning.md): optimiser, budget, network size, window
# and the sampler's cost (samples and strided steps, which the 2 s reconstruction cap binds).
# Lorenz-96's 20 features make a pass about 7 times a 3-feature one (the feature attention
# runs at every time position): there 300 CPU-s of training hold at most about 10 epochs of
# the smallest network, and 2 CPU-s of sampling a few strided steps of one or two samples.
SEARCH_SPACE: dict[str, Any] = {
    "lr": FloatRange(2e-4, 5e-3, log=True),
    "channels": Choice([16, 32, 64]),
    "layers": IntRange(1, 4),
    "heads": Choice([2, 4, 8]),
    "epochs": IntRange(5, 40, step=5),
    "batch_size": Choice([8, 16, 32]),
    "window": Choice([50, 100, 200]),
    "n_samples": IntRange(1, 9),
    "sample_steps": Choice([5, 10, 25, 50]),
    "per_system": {
        "lorenz96": {
            "channels": Choice([16, 32]),
            "epochs": IntRange(2, 10, step=2),
            "n_samples": IntRange(1, 3),
            "sample_steps": Choice([5, 10]),
        }
    },
}


class CSDI(OneNetworkState, Method):
    """CSDI imputation of the state channels; returns the samples and their median."""

    name = "csdi"
    network_attribute = "net"
    version = "4"
    # partial observation: CSDI conditions on any set of observed entries
    capabilities = Capabilities(
        probabilistic=True, needs_torch=True, trainable=True, partial_observation=True
    )
    sampling_keys = frozenset({"n_samples", "stride", "sample_steps"})
    search_space = SEARCH_SPACE
    profiles = {
        "smoke": {
            **_REFERENCE,
            "layers": 1,
            "channels": 16,
            "heads": 2,
            "step_emb": 32,
            "time_emb": 16,
            "feature_emb": 4,
            "steps": 20,
            "window": 50,
            "stride": 40,
            "n_samples": 3,
            "n_train": 16,
            "n_val": 4,
            "windows_per_traj": 4,
            "epochs": 4,
            "patience": 4,
            "max_seconds": 30.0,
        },
        # the best in-cap trial of the Lorenz-63 study (docs/tuning.md; leaderboard/tuning/
        # csdi-lorenz63.json: trial 9, validation score 6.76, 65 CPU-s of training, 0.64
        # CPU-s per reconstruction), carried to the other systems
        "cpu": {
            **_REFERENCE,
            "dropout": 0.0,
            "layers": 1,
            "channels": 32,
            "heads": 4,
            "time_emb": 32,
            "lr": 3.29e-3,
            "window": 50,
            "stride": None,  # windows side by side: a stride of one window
            "n_train": 900,
            "n_val": 20,
            "windows_per_traj": 1,
            # every training mask in the benchmark's pattern: lower validation RMSE on four
            # systems, a tie on Hyper5D (module docstring)
            "protocol_share": 1.0,
            "n_samples": 2,
            "sample_steps": 25,
            # an epoch budget, not a wall clock, so the cached network does not depend on the
            # machine's load
            "epochs": 25,
            "batch_size": 16,
            "patience": 40,
            "max_seconds": None,
            # an epoch and a sample cost about in proportion to the state dimension (the
            # feature transformer's tokens): only these budget-bound knobs are adapted
            "per_system": {"lorenz96": {"epochs": 15, "n_samples": 1, "sample_steps": 10}},
        },
        "paper": {
            **_REFERENCE,
            "window": 1000,
            "stride": 1000,
            "n_samples": 100,
            "n_train": 900,
            "n_val": 100,
            "windows_per_traj": 1,
            "epochs": 200,
            "patience": 200,
            "max_seconds": None,
        },
    }

    def __init__(self, system: Any, config: dict[str, Any] | None = None, device: str = "cpu") -> None:
        from pidm_bench.methods.common.torch_utils import seeded
        from pidm_bench.methods.csdi.diffusion import QuadSchedule
        from pidm_bench.methods.csdi.model import CSDINet

        super().__init__(system, config, device)
        c = self.config
        self.net = seeded(
            c["seed"],
            lambda: CSDINet(
                system.state_dim,
                c["channels"],
                c["layers"],
                c["heads"],
                c["step_emb"],
                c["time_emb"],
                c["feature_emb"],
                c["dropout"],
            ),
        ).to(device)
        self.schedule = QuadSchedule(c["beta_start"], c["beta_end"], c["steps"], device)
        self.protocol = get_protocol(DEFAULT_PROTOCOL)

    def _standardise(self, x_norm: np.ndarray) -> torch.Tensor:
        """(N, L, D) normalised -> (N, K=D, L) standardised tensor."""
        import torch

        x = torch.as_tensor(x_norm, dtype=torch.float32, device=self.device)
        return ((x - self.net.feature_mean) / self.net.feature_std).transpose(1, 2)

    def _loss(self, batch: tuple[torch.Tensor, int]) -> torch.Tensor:
        """Noise loss of clean windows (B, K, W) under random (or protocol) masks with noisy
        conditioning values; all randomness from the batch's own seed."""
        import torch

        from pidm_bench.methods.common.torch_utils import torch_generator
        from pidm_bench.methods.csdi.diffusion import noise_loss, protocol_cond_mask, random_cond_mask

        target, seed = batch
        c = self.config
        g = torch_generator(seed, self.device)
        shape = tuple(target.shape)
        mask = random_cond_mask(shape, g, self.device)
        if c["protocol_share"] > 0:
            use_protocol = torch.rand(shape[0], generator=g, device=self.device) < c["protocol_share"]
            pattern = protocol_cond_mask(shape, self.protocol.density, g, self.device)
            mask = torch.where(use_protocol[:, None, None], pattern, mask)
        noise_std = self.protocol.noise_std / self.net.feature_std[None, :, None]
        cond_values = target + noise_std * torch.randn(shape, generator=g, device=self.device)
        return noise_loss(self.net, self.schedule, target, cond_values, mask, g)

    def fit(self, data: TrainingData) -> dict[str, Any]:
        from pidm_bench.methods.common.windows import fit_on_windows

        return fit_on_windows(
            network=self.net,
            config=self.config,
            data=data,
            window=self.config["window"],
            val_windows_per_traj=4,
            standardise=self._standardise,
            loss=self._loss,
            desc=f"csdi {self.system.name}",
            progress=self.progress,
        )

    def _impute(self, cond_values: torch.Tensor, cond_mask: torch.Tensor, seeds: np.ndarray) -> torch.Tensor:
        """Samples (B, S, K, L) in standardised units for B trials, window by window; trial b's
        noise comes from its own generator, so its samples do not depend on the batch."""
        import torch

        from pidm_bench.methods.common.torch_utils import torch_generator
        from pidm_bench.methods.csdi.diffusion import sample, window_owner, window_starts

        c = self.config
        b, k, length = cond_values.shape
        window = min(c["window"], length)
        starts = window_starts(length, window, c["stride"] or window)
        rows = torch.as_tensor(starts[:, None] + np.arange(window), device=self.device)
        n_seq = c["n_samples"] * len(starts)  # sequences per trial

        def windows(v: torch.Tensor) -> torch.Tensor:  # (B, K, L) -> (B * S * n_win, K, W)
            w = v[:, :, rows].permute(0, 2, 1, 3)[:, None].expand(-1, c["n_samples"], -1, -1, -1)
            return w.reshape(-1, k, window)

        vals, masks = windows(cond_values), windows(cond_mask)
        chunk = max(1, c["chunk_tokens"] // (k * window))
        group = max(1, chunk // n_seq)
        gens = [torch_generator(s, self.device) for s in seeds]
        out = []
        for g0 in range(0, b, group):
            g_gens = gens[g0 : g0 + group]
            sl = slice(g0 * n_seq, (g0 + len(g_gens)) * n_seq)

            def draw(g_gens=g_gens):
                return torch.cat(
                    [torch.randn((n_seq, k, window), generator=g, device=self.device) for g in g_gens]
                )

            out.append(sample(self.net, self.schedule, vals[sl], masks[sl], draw, chunk, c["sample_steps"]))
        x = torch.cat(out).reshape(b, c["n_samples"], len(starts), k, window)
        owner, pos = window_owner(length, window, starts)
        stitched = x.permute(2, 4, 0, 1, 3)[torch.as_tensor(owner), torch.as_tensor(pos)]  # (L, B, S, K)
        return stitched.permute(1, 2, 3, 0)

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        import torch

        self.net.eval()
        cond_values = self._standardise(np.nan_to_num(batch.y_norm))
        # an entry conditions the imputation where its step is observed and its value finite
        # (under partial observation only the observed channels are)
        observed = batch.mask[:, :, None] & np.isfinite(batch.y_norm)
        cond_mask = torch.as_tensor(observed.transpose(0, 2, 1).copy(), device=self.device)
        with torch.no_grad():
            x = self._impute(cond_values, cond_mask, batch.seeds)
        x = torch.where(cond_mask[:, None], cond_values[:, None], x)
        x = x.transpose(2, 3) * self.net.feature_std + self.net.feature_mean  # (B, S, L, D) normalised
        samples = batch.normalisation.denormalise_states(x.cpu().double().numpy())
        # float32 samples: half the wire (the median above is of the float64 ones)
        return Reconstruction(states=np.median(samples, axis=1), samples=samples.astype(np.float32))

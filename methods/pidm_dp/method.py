"""The built-in methods of the PIDM-DP family, all on one trained network:

* ``pidm-dp``: the paper's method (Algorithm 1, guidance of sections 4.4-4.6);
* ``pure-ai``: lambda_base = 0 with the data guidance kept, the ablation the paper's text
  describes;
* ``ddpm-prior``: the network sampled with no guidance at all, which is what the paper's
  code ran as "Pure AI" (shared/reference/paper_code_facts.md).

``fit_identity`` holds only the training keys, so the runner trains once for all three.

``posterior_samples`` K (a sampling key, 1 in every profile): with K > 1 each trial also
returns K samples (``Reconstruction.samples``, float32), scored by CRPS, coverage and rank
histograms: the point estimate's own draw, unchanged, and K - 1 more drawn in one more
sampler call from seeds derived from the trial's (``extra_seeds``), so the point estimate
and its records stay what K = 1 gives. The cost is K times the sampling (K = 8: eight
times the reconstruction's CPU time per trial, about 8 s at the cpu profile's 1 s), and
the batch of the extra call is K - 1 times the runner's.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction, TrainingData
from pidm_bench.methods.common.network_state import OneNetworkState
from pidm_bench.methods.pidm_dp.config import PROFILES, SEARCH_SPACE, TRAINING_KEYS, sampler_settings

if TYPE_CHECKING:
    from pidm_bench.methods.pidm_dp.sampler import LossHook
    from pidm_bench.methods.pidm_dp.unet import UNet1D

NETWORK_FAMILY = "pidm-dp-network"
NETWORK_VERSION = "1"


def build_network(config: dict[str, Any], channels: int) -> UNet1D:
    from pidm_bench.methods.pidm_dp.unet import UNet1D

    return UNet1D(
        channels,
        widths=config["widths"],
        time_dim=int(config["time_dim"]),
        heads=int(config["heads"]),
        skip=config["skip"],
    )


class PIDMDP(OneNetworkState, Method):
    """PIDM-DP: guided reverse diffusion over the joint state + parameter tensor."""

    name = "pidm-dp"
    version = "2"
    # partial observation: the data term covers the observed entries only, the physics term
    # (and the prior) carry the others
    capabilities = Capabilities(
        estimates_parameters=True, needs_torch=True, trainable=True, partial_observation=True
    )
    guided: ClassVar[bool] = True
    variant: ClassVar[dict[str, Any]] = {}
    profiles: ClassVar[dict[str, dict[str, Any]]] = copy.deepcopy(PROFILES)
    search_space: ClassVar[dict[str, Any]] = SEARCH_SPACE

    def __init__(self, system, config=None, device: str = "cpu") -> None:
        from pidm_bench.methods.pidm_dp.diffusion import Schedule

        super().__init__(system, config, device)
        self.schedule = Schedule(
            int(self.config["T"]), float(self.config["beta_start"]), float(self.config["beta_end"])
        )
        self.channels = system.state_dim + system.param_dim
        self.model = build_network(self.config, self.channels).to(device)

    @classmethod
    def default_config(cls, profile: str, system=None) -> dict[str, Any]:
        config = super().default_config(profile, system)
        config.update(cls.variant)
        return config

    def fit_identity(self) -> dict[str, Any]:
        return {
            "method": NETWORK_FAMILY,
            "version": NETWORK_VERSION,
            "config": {k: self.config[k] for k in TRAINING_KEYS},
        }

    def fit(self, data: TrainingData) -> dict[str, Any]:
        import torch

        from pidm_bench.methods.common.torch_utils import TrainConfig, count_parameters
        from pidm_bench.methods.pidm_dp.training import fit_network, joint_tensor

        c = self.config
        train_set = data.load("train", int(c["n_train"]))
        val_set = data.load("val", int(c["n_val"]))
        torch.manual_seed(int(c["seed"]))  # the network's initial weights
        self.model = build_network(c, self.channels)
        cfg = TrainConfig(
            epochs=int(c["epochs"]),
            lr=float(c["lr"]),
            weight_decay=float(c["weight_decay"]),
            min_lr=float(c["min_lr"]),
            grad_clip=float(c["grad_clip"]),
            patience=int(c["patience"]),
            max_seconds=c["max_train_seconds"],
            monitor=data.monitor,
        )
        facts = fit_network(
            self.model,
            self.schedule,
            joint_tensor(train_set.states, train_set.params, data.normalisation),
            joint_tensor(val_set.states, val_set.params, data.normalisation),
            cfg,
            batch_size=int(c["batch_size"]),
            seed=int(c["seed"]),
            device=self.device,
            progress=bool(c["progress"]) and self.progress,
        )
        facts["n_parameters"] = count_parameters(self.model)
        return facts

    def reconstruct(self, batch: ObservationBatch, hook: LossHook | None = None) -> Reconstruction:
        """Sample one reconstruction per trial (and ``posterior_samples`` - 1 more where it
        is above 1); ``hook`` rewrites the per-trial guidance loss (tests only: it exercises
        the non-finite skip and the exception fallback)."""
        import torch

        from pidm_bench.methods.common.torch_utils import torch_generator
        from pidm_bench.methods.pidm_dp.guidance import GuidanceLoss, physics_residual, split_joint
        from pidm_bench.methods.pidm_dp.sampler import GuidedSampler

        c, d = self.config, self.system.state_dim
        loss = GuidanceLoss.from_observations(
            self.system,
            batch.normalisation,
            batch.dt,
            batch.y_norm,
            batch.mask,
            float(c["w_data"]),
            c["data_reduction"],
            device=self.device,
        )
        sampler = GuidedSampler(
            self.model.eval().requires_grad_(False),
            self.schedule,
            sampler_settings(c, self.system, self.guided),
        )
        generators = [torch_generator(s, self.device) for s in batch.seeds]
        result = sampler.sample(
            (self.channels, batch.mask.shape[1]),
            generators,
            loss,
            hook=hook,
            progress=bool(c["progress"]) and self.progress,
        )
        with torch.no_grad():
            states, per_step, pooled = split_joint(result.x0, d, batch.normalisation)
            misfit = loss.data(result.x0) * (1.0 if c["data_reduction"] == "entry" else 1.0 / d)
            residual = physics_residual(states, pooled, self.system, batch.dt)
        per_step = per_step.double().cpu().numpy()
        params = np.median(per_step[:, : int(c["param_median_steps"])], axis=1)
        diagnostics = [
            {
                **{k: int(v[b]) for k, v in result.counts.items()},
                "params_pooled_mean": pooled[b].double().cpu().numpy().tolist(),
                "data_rmse_norm": float(misfit[b].sqrt()),
                "physics_mse": float(residual[b]),
            }
            for b in range(len(batch))
        ]
        point = states.double().cpu().numpy()
        samples = None
        if int(c["posterior_samples"]) > 1:
            first = point[:, None].astype(np.float32)
            samples = np.concatenate([first, self._extra_samples(batch, sampler)], axis=1)
        return Reconstruction(states=point, params=params, samples=samples, diagnostics=diagnostics)

    def _extra_samples(self, batch: ObservationBatch, sampler: Any) -> np.ndarray:
        """(B, K - 1, L, D) more draws of every trial's states, float32, from the seeds
        ``extra_seeds`` gives, sampled together in one call of ``sampler``."""
        import torch

        from pidm_bench.methods.common.torch_utils import torch_generator
        from pidm_bench.methods.pidm_dp.guidance import GuidanceLoss, split_joint

        c, extra = self.config, int(self.config["posterior_samples"]) - 1
        loss = GuidanceLoss.from_observations(
            self.system,
            batch.normalisation,
            batch.dt,
            np.repeat(batch.y_norm, extra, axis=0),
            np.repeat(batch.mask, extra, axis=0),
            float(c["w_data"]),
            c["data_reduction"],
            device=self.device,
        )
        seeds = extra_seeds(batch.seeds, extra)
        generators = [torch_generator(s, self.device) for s in seeds.ravel()]
        result = sampler.sample((self.channels, batch.mask.shape[1]), generators, loss)
        with torch.no_grad():
            states = split_joint(result.x0, self.system.state_dim, batch.normalisation)[0]
        return states.float().cpu().numpy().reshape(len(batch), extra, *states.shape[1:])


def extra_seeds(seeds: np.ndarray, extra: int) -> np.ndarray:
    """(B, extra) seeds of a trial's draws after its first, from its seed and the draw's
    number: none is the trial's own seed, so no extra draw repeats the point estimate."""
    return np.array(
        [
            [
                int(np.random.SeedSequence([int(s) % 2**63, j]).generate_state(1, np.uint64)[0])
                for j in range(1, extra + 1)
            ]
            for s in seeds
        ],
        dtype=np.uint64,
    )


class PureAI(PIDMDP):
    """PIDM-DP with lambda_base = 0: the data guidance alone (the paper text's ablation)."""

    name = "pure-ai"
    variant = {"lambda_base": 0.0}
    search_space = {}  # pidm-dp's network and profile: its study decides for both


class DDPMPrior(PIDMDP):
    """The trained network sampled without guidance (the paper code's "Pure AI")."""

    name = "ddpm-prior"
    guided = False
    search_space = {}  # pidm-dp's network and profile: its study decides for both

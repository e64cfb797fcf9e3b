"""``gru-ode``: a GRU-ODE-Bayes filter (De Brouwer et al. 2019, "GRU-ODE-Bayes: continuous
modeling of sporadically-observed time series", NeurIPS), trained on masked, noisy
observations of the training trajectories.

The model (facts from the reference repository edebrouwer/gru_ode_bayes, its Brusselator
example: ``full_gru_ode``, no imputation input, ``logvar`` readout, ``masked_mlp`` jump):

* between observations the hidden state ``h`` (H,) follows the autonomous full GRU-ODE
  ``dh/dt = (1 - z) * (u - h)``, ``r = sigmoid(W_r h)``, ``z = sigmoid(W_z h)``,
  ``u = tanh(W_h (r * h))``, integrated with Euler steps of ``dt`` (0.05, the sample grid);
* a readout MLP ``p(h) = (mean, logvar)`` per feature (H -> p_hidden -> 2D, ReLU);
* at an observation ``x`` with mask ``m`` (the "Bayesian jump"): per feature
  ``[x, mean, logvar, (x - mean)/std]`` through a per-feature linear prep layer (4 ->
  prep_hidden, ReLU), masked, flattened, then a GRUCell update of ``h``;
* loss: the Gaussian negative log-likelihood of the observations under the pre-jump
  readout, plus ``mixing`` times the KL divergence from the post-jump readout to
  N(x, obs_std^2); the example uses hidden 50, prep/p hidden 25, mixing 1e-4, Adam lr 1e-3,
  weight decay 5e-4, 200 epochs, batch 100; Xavier-uniform weights, biases 0.05.

Our choices: observations are drawn from the clean training trajectories with the
benchmark protocol (fresh masks and noise each epoch), so the model trains on exactly the
kind of data it is tested on; the KL target std is the protocol's noise (0.05 normalised,
where the reference used 0.01 for its own data); the loss is averaged per observed entry
rather than summed; optimisation uses the shared AdamW loop with cosine decay and model
selection on validation loss. The ``cpu`` profile trains on random windows of the training
trajectories for 40 epochs (about 5 minutes); ``paper`` trains on whole trajectories. The
reconstruction is the readout mean at every step after the jump, i.e. the forward filter
only, as in the original (no smoothing pass).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction, TrainingData
from pidm_bench.core.search_space import Choice, FloatRange, IntRange
from pidm_bench.methods.common.network_state import OneNetworkState
from pidm_bench.methods.common.observations import observe_split

if TYPE_CHECKING:
    import torch

_MODEL = {"hidden": 50, "p_hidden": 25, "prep_hidden": 25, "mixing": 1e-4, "obs_std": 0.05}
_OPTIM = {"lr": 1e-3, "weight_decay": 5e-4, "grad_clip": 1.0, "seed": 0}

# What ``pidm-bench tune`` searches (docs/tuning.md): optimiser, budget, hidden size and the
# training window. The epoch range is sized to the 300 CPU-s cap: the reference-sized
# network (hidden 50) trains about 25 epochs of batch 64 on windows of 200 steps in 300 s
# on one core, Lorenz-96 about 15.
SEARCH_SPACE: dict[str, Any] = {
    "lr": FloatRange(3e-4, 1e-2, log=True),
    "hidden": Choice([25, 50, 100, 200]),
    "epochs": IntRange(5, 40, step=5),
    "batch_size": Choice([32, 64, 128]),
    "window": Choice([100, 200, 400]),
    "per_system": {"lorenz96": {"epochs": IntRange(4, 20, step=2)}},
}


class GRUODE(OneNetworkState, Method):
    """GRU-ODE-Bayes forward filter; the reconstruction is its mean at every step."""

    name = "gru-ode"
    version = "3"
    # partial observation: the jump prepares each observed feature, the others are zeroed
    capabilities = Capabilities(needs_torch=True, trainable=True, partial_observation=True)
    search_space = SEARCH_SPACE
    profiles = {
        "smoke": {
            **_MODEL,
            **_OPTIM,
            "hidden": 16,
            "p_hidden": 16,
            "prep_hidden": 8,
            "n_train": 16,
            "n_val": 4,
            "window": 100,
            "batch_size": 16,
            "epochs": 3,
            "patience": 3,
            "max_seconds": 30.0,
        },
        # the best in-cap trial of the Lorenz-63 study (docs/tuning.md; leaderboard/tuning/
        # gru-ode-lorenz63.json: trial 14, validation score 3.94, 245 CPU-s of training)
        "cpu": {
            **_MODEL,
            **_OPTIM,
            "hidden": 100,
            "lr": 5.91e-3,
            "n_train": 900,
            "n_val": 20,
            "window": 100,
            "batch_size": 32,
            "epochs": 35,  # epochs, not a wall clock, fix the cached network
            "patience": 8,
            "max_seconds": None,
            # Lorenz-96's 20 inputs make an epoch about 3.5 times a Lorenz-63 one: only the
            # budget-bound epochs are adapted to the 300 CPU-s cap (docs/tuning.md)
            "per_system": {"lorenz96": {"epochs": 18}},
        },
        "paper": {
            **_MODEL,
            **_OPTIM,
            "n_train": 900,
            "n_val": 100,
            "window": 1000,
            "batch_size": 100,
            "epochs": 200,
            "patience": 200,
            "max_seconds": None,
        },
    }

    def __init__(self, system: Any, config: dict[str, Any] | None = None, device: str = "cpu") -> None:
        super().__init__(system, config, device)

        from pidm_bench.methods.common.torch_utils import seeded
        from pidm_bench.methods.gru_ode.network import GRUODEBayes

        c = self.config
        self.model = seeded(
            c["seed"],
            lambda: GRUODEBayes(
                system.state_dim,
                c["hidden"],
                c["p_hidden"],
                c["prep_hidden"],
                dt=0.05,
                obs_std=c["obs_std"],
                mixing=c["mixing"],
            ),
        ).to(device)

    def _tensors(self, mask: np.ndarray, y_norm: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        import torch

        y = torch.as_tensor(np.nan_to_num(y_norm), dtype=torch.float32, device=self.device)
        # per entry: a step's channels that a partial protocol leaves out are NaN
        observed = mask[:, :, None] & np.isfinite(y_norm)
        return y, torch.as_tensor(observed, device=self.device)

    def fit(self, data: TrainingData) -> dict[str, Any]:
        from pidm_bench.methods.common.torch_utils import TrainConfig, train

        c = self.config
        norm = data.normalisation
        train_states = data.load("train", c["n_train"]).states
        val_states = data.load("val", c["n_val"]).states
        val_batch = self._tensors(*observe_split(val_states, norm, seed=c["seed"] + 1))
        n_traj, n_steps, _ = train_states.shape
        window = min(c["window"], n_steps)

        def train_batches(epoch: int):
            # fresh masks and noise every epoch, and one random window per trajectory
            mask, y_norm = observe_split(train_states, norm, seed=c["seed"] + 1000 + epoch)
            rng = np.random.default_rng([c["seed"], epoch])
            starts = rng.integers(0, n_steps - window + 1, size=n_traj)
            rows = np.arange(window)[None] + starts[:, None]
            mask = np.take_along_axis(mask, rows, axis=1)
            y_norm = np.take_along_axis(y_norm, rows[..., None], axis=1)
            order = rng.permutation(n_traj)
            for i in range(0, n_traj, c["batch_size"]):
                idx = order[i : i + c["batch_size"]]
                yield self._tensors(mask[idx], y_norm[idx])

        config = TrainConfig(
            epochs=c["epochs"],
            lr=c["lr"],
            weight_decay=c["weight_decay"],
            grad_clip=c["grad_clip"],
            patience=c["patience"],
            max_seconds=c["max_seconds"],
            monitor=data.monitor,
        )
        return train(
            self.model,
            lambda b: self.model(*b)[1],
            train_batches,
            lambda: [val_batch],
            config,
            desc=f"gru-ode {self.system.name}",
            progress=self.progress,
        )

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        import torch

        self.model.eval()
        with torch.no_grad():
            means, _ = self.model(*self._tensors(batch.mask, batch.y_norm))
        states = batch.normalisation.denormalise_states(means.cpu().double().numpy())
        return Reconstruction(states=states)

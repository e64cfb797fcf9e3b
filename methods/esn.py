"""``esn``: an echo state network fitted on clean training trajectories and run in closed
loop on a test trial, taking the observation wherever one exists.

Sources: Jaeger (2001), "The echo state approach to analysing and training recurrent
neural networks" (GMD report 148): input weights uniform in (-s, s), a sparse random
reservoir scaled to spectral radius rho, leaky tanh update, washout, ridge readout;
Pathak et al. (2018), "Model-free prediction of large spatiotemporally chaotic systems
from data", PRL 120, 024102: closed-loop prediction and the squared half of the reservoir
in the readout features, which breaks the odd symmetry of tanh. The paper's setting
(shared/reference/baseline_sources.md): 500 units, spectral radius 0.95, density 5%,
input scale 0.1, ridge 1e-6, 50 training trajectories.

Notation: ``u_t`` (D,) the input at step t (normalised state), ``r_t`` (n,) the reservoir
state, ``f(r)`` the readout features ``[1, r, r_even^2]``, ``W_out`` the readout, so that
``r_{t+1} = (1 - a) r_t + a tanh(W r_t + W_in u_t)`` and ``u_hat_{t+1} = W_out f(r_{t+1})``.
The features are built by one function at training and at test time (the paper's code
had an off-by-one between the two).

Differences from the paper's code: the network works in normalised units (the paper's in
physical units); the ``cpu`` profile drives the reservoir during training with the clean
inputs plus Gaussian noise of std ``train_noise`` (the usual ESN regulariser for closed-loop
stability; without it the closed loop on Lorenz63 locks into a saturated state) and picks
the input scale, ``train_noise`` and the ridge from small grids by closed-loop
reconstruction error on validation trajectories observed with the benchmark protocol (the
``paper`` profile keeps input scale 0.1, no noise and ridge 1e-6). A larger input scale
makes the reservoir forget faster, so it re-synchronises sooner after each observation.
Closed-loop predictions are clipped to ``+-clip`` normalised units so an unstable readout
cannot overflow.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction, TrainingData
from pidm_bench.core.search_space import FloatRange, IntRange
from pidm_bench.methods.common.observations import observe_split

_SHARED = {
    "units": 500,
    "spectral_radius": 0.95,
    "density": 0.05,
    "leak": 1.0,
    "washout": 100,
    "clip": 2.0,
    "squared_features": True,
    "seed": 0,
}

# What ``pidm-bench tune`` searches (docs/tuning.md): the reservoir and the training set's
# size (input scale, training noise and ridge are chosen inside ``fit`` from its grids, on
# val[:n_val]). At most 1000 units of 100 trajectories keeps a fit near 2 GB of memory.
SEARCH_SPACE: dict[str, Any] = {
    "units": IntRange(100, 1000, step=100),
    "spectral_radius": FloatRange(0.5, 1.2),
    "leak": FloatRange(0.1, 1.0),
    "density": FloatRange(0.01, 0.2, log=True),
    "n_train": IntRange(20, 100, step=10),
}


def _candidate_label(key: tuple[float, float, float]) -> str:
    """The validation-score label of an (input scale, training noise, ridge) candidate."""
    return f"input_scale={key[0]:g},noise={key[1]:g},ridge={key[2]:g}"


class ESN(Method):
    """Echo state network with a ridge readout, closed loop with observation substitution."""

    name = "esn"
    version = "3"
    # partial observation: the unobserved channels are always the network's own prediction
    capabilities = Capabilities(trainable=True, partial_observation=True)
    search_space = SEARCH_SPACE
    profiles = {
        "smoke": {
            **_SHARED,
            "units": 100,
            "n_train": 8,
            "n_val": 4,
            "input_scale_grid": [0.1, 0.5],
            "noise_grid": [0.0, 0.02],
            "ridge_grid": [1e-6, 1e-2],
        },
        # the best trial of the Lorenz-63 study (docs/tuning.md; leaderboard/tuning/
        # esn-lorenz63.json: trial 8, validation score 5.12, 105 CPU-s of training)
        "cpu": {
            **_SHARED,
            "units": 1000,
            "spectral_radius": 0.594,
            "leak": 0.606,
            "density": 0.0192,
            "n_train": 50,
            "n_val": 20,
            "input_scale_grid": [0.1, 0.5],
            "noise_grid": [0.0, 0.05, 0.1],
            "ridge_grid": [1e-6, 1e-4, 1e-2, 1.0],
        },
        "paper": {
            **_SHARED,
            "n_train": 50,
            "n_val": 0,
            "input_scale_grid": [0.1],
            "noise_grid": [0.0],
            "ridge_grid": [1e-6],
        },
    }

    def __init__(self, system: Any, config: dict[str, Any] | None = None, device: str = "cpu") -> None:
        super().__init__(system, config, device)
        self.w_in_unit, self.w_res = self._reservoir()
        self.input_scale = float(self.config["input_scale_grid"][0])
        self.w_out: np.ndarray | None = None

    def _reservoir(self) -> tuple[np.ndarray, np.ndarray]:
        """Input weights (n, D) uniform in (-1, 1), to be multiplied by the input scale s,
        and the sparse reservoir (n, n), dense, rescaled to the configured spectral radius."""
        c = self.config
        rng = np.random.default_rng(c["seed"])
        n, d = c["units"], self.system.state_dim
        w_in = rng.uniform(-1.0, 1.0, size=(n, d))
        w = scipy.sparse.random(
            n,
            n,
            density=c["density"],
            random_state=rng,
            data_rvs=lambda k: rng.uniform(-1.0, 1.0, k),
            format="csr",
        )
        radius = abs(
            scipy.sparse.linalg.eigs(w, k=1, which="LM", return_eigenvectors=False, v0=np.ones(n))[0]
        )
        return w_in, (w * (c["spectral_radius"] / radius)).toarray()

    def _step(self, r: np.ndarray, u: np.ndarray, input_scales: np.ndarray) -> np.ndarray:
        """One leaky reservoir update for J blocks of B rows: r (J, B, n), u (J, B, D), input
        weights ``input_scales[j] * w_in_unit`` for block j (input_scales (J,)).

        ``np.matmul`` on the (J, B, .) stacks makes one BLAS call per block of B rows, the
        call that block makes alone, so its rows come out bitwise as they do alone: BLAS picks
        its kernel from the shape of a call (GEMV for one row, OpenBLAS's small-matrix kernels
        on AVX-512 CPUs up to M N K = 100^3, a threaded split above a size) and the rounding
        comes with the kernel, so one (J B, n) product would put a block's rows on another
        kernel than its own."""
        a = self.config["leak"]
        drive = np.matmul(r, self.w_res.T) + input_scales[:, None, None] * np.matmul(u, self.w_in_unit.T)
        return (1.0 - a) * r + a * np.tanh(drive)

    def _features(self, r: np.ndarray) -> np.ndarray:
        """Readout features ``[1, r, r_even^2]`` of reservoir states r (..., n)."""
        parts = [np.ones(r.shape[:-1] + (1,)), r]
        if self.config["squared_features"]:
            parts.append(r[..., ::2] ** 2)
        return np.concatenate(parts, axis=-1)

    def _teacher_forced(self, u: np.ndarray, input_scale: float) -> np.ndarray:
        """Reservoir states r_1..r_{L-1} (..., N, L-1, n) driven by the true inputs u (..., N, L, D);
        each block of N trajectories (one per index of the leading axes) is driven as its own
        batch (``_step``), so it comes out as it does alone."""
        blocks = u.reshape((-1,) + u.shape[-3:])
        n_blocks, n_traj, n_steps, _ = blocks.shape
        scales = np.full(n_blocks, float(input_scale))
        r = np.zeros((n_blocks, n_traj, self.config["units"]))
        states = np.empty((n_blocks, n_traj, n_steps - 1, r.shape[-1]))
        for t in range(n_steps - 1):
            r = self._step(r, blocks[:, :, t], scales)
            states[:, :, t] = r
        return states.reshape(u.shape[:-2] + states.shape[-2:])

    def _closed_loop(
        self, mask: np.ndarray, y_norm: np.ndarray, w_outs: np.ndarray, input_scales: np.ndarray
    ) -> np.ndarray:
        """Reconstructions (K, B, L, D), normalised, one per readout ``w_outs`` (K, D, F) with
        its input scale ``input_scales`` (K,): the network starts from r = 0 at each trial's
        first observation and feeds back its own prediction except where an observation
        exists (per entry: ``mask`` is (B, L) for whole observed steps or (B, L, D) for
        observed entries, as under partial observation); before the first observation the
        first observed value is held.

        The K readouts run as one batch of K blocks of B trials (block k: the trials under
        readout k), so a step is one numpy call per operation for all of them, which is what
        makes validating a fit's candidate readouts cheap; each block's products are their own
        BLAS calls (``_step``; the readout: one (B, F) @ (F, D) call per block), so every block
        comes out bitwise as it does alone."""
        n_trials, n_steps, _ = y_norm.shape
        k = len(w_outs)
        entries = np.broadcast_to(mask[..., None], y_norm.shape) if mask.ndim == 2 else mask
        first = entries.any(axis=-1).argmax(axis=1)
        held = y_norm[np.arange(n_trials), first]
        out = np.broadcast_to(held[None, :, None], (k,) + y_norm.shape).copy()
        scales = np.asarray(input_scales, dtype=float)
        w_t = np.asarray(w_outs).transpose(0, 2, 1)
        r = np.zeros((k, n_trials, self.config["units"]))
        u = out[:, :, 0]
        clip = self.config["clip"]
        for t in range(n_steps - 1):
            started = (t >= first)[:, None]
            r = np.where(started, self._step(r, u, scales), r)
            pred = np.matmul(self._features(r), w_t)
            u = np.where(entries[:, t + 1], y_norm[:, t + 1], np.clip(pred, -clip, clip))
            out[:, :, t + 1] = np.where(started, u, out[:, :, t + 1])
        return out

    def _readouts(self, u: np.ndarray, input_scale: float) -> dict[tuple[float, float], np.ndarray]:
        """Ridge readouts ``W_out = Y F^T (F F^T + beta I)^-1``, one per (training noise,
        ridge beta) of the grids, from teacher forcing on u (N, L, D) plus input noise of
        that std; the noise levels drive the reservoir as one batch (one numpy call per
        operation and step for all of them), each level its own block of N trajectories, which
        comes out as it does alone."""
        c = self.config
        noises = c["noise_grid"]
        noisy = np.stack(
            [
                u + noise * np.random.default_rng([c["seed"], int(noise * 1e6)]).standard_normal(u.shape)
                for noise in noises
            ]
        )
        driven = self._teacher_forced(noisy, input_scale)
        targets = u[:, c["washout"] + 1 :].reshape(-1, u.shape[-1])
        readouts = {}
        for j, noise in enumerate(noises):
            feats = self._features(driven[j, :, c["washout"] :])
            feats = feats.reshape(-1, self._n_features())
            gram, cross = feats.T @ feats, feats.T @ targets
            for beta in c["ridge_grid"]:
                readouts[noise, beta] = scipy.linalg.solve(
                    gram + beta * np.eye(len(gram)), cross, assume_a="pos"
                ).T
        return readouts

    def fit(self, data: TrainingData) -> dict[str, Any]:
        c = self.config
        norm = data.normalisation
        train = data.load("train", c["n_train"])
        u = norm.normalise_states(train.states)
        candidates = {
            (scale, noise, beta): w
            for scale in c["input_scale_grid"]
            for (noise, beta), w in self._readouts(u, scale).items()
        }
        scores: dict[str, float] = {}
        best = next(iter(candidates))
        if c["n_val"] > 0 and len(candidates) > 1:
            val = data.load("val", c["n_val"])
            mask, y_norm = observe_split(val.states, norm, seed=c["seed"])
            truth = norm.normalise_states(val.states)
            keys = list(candidates)
            runs = self._closed_loop(
                mask,
                np.nan_to_num(y_norm),
                np.stack([candidates[key] for key in keys]),
                np.array([key[0] for key in keys]),
            )
            for key, run in zip(keys, runs, strict=True):
                scores[_candidate_label(key)] = float(np.sqrt(np.mean((run - truth) ** 2)))
            best = min(candidates, key=lambda k: scores[_candidate_label(k)])
        self.input_scale, self.w_out = float(best[0]), candidates[best]
        return {
            "input_scale": best[0],
            "train_noise": best[1],
            "ridge": best[2],
            "val_rmse_norm": scores,
            "n_train": len(train),
        }

    def _n_features(self) -> int:
        n = self.config["units"]
        return 1 + n + (len(range(0, n, 2)) if self.config["squared_features"] else 0)

    def save(self, directory: Path) -> None:
        directory.mkdir(parents=True, exist_ok=True)
        np.savez(directory / "esn.npz", w_out=self.w_out, input_scale=self.input_scale)

    def load(self, directory: Path) -> None:
        saved = np.load(directory / "esn.npz")
        self.w_out, self.input_scale = saved["w_out"], float(saved["input_scale"])

    def parameter_count(self) -> int | None:
        # the ridge readout is what is learned (the reservoir is drawn from the seed)
        return None if self.w_out is None else int(self.w_out.size)

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        if self.w_out is None:
            raise RuntimeError("esn: call fit (or load) before reconstruct")
        observed = batch.mask[:, :, None] & np.isfinite(batch.y_norm)
        (states,) = self._closed_loop(
            observed, np.nan_to_num(batch.y_norm), self.w_out[None], np.array([self.input_scale])
        )
        return Reconstruction(states=batch.normalisation.denormalise_states(states))

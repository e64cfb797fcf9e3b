"""``4dvar``: weak-constraint 4D-Var over the whole test window, the trajectory and the
parameters estimated together, through the same differentiable DP5 step and the same
one-step residual as PIDM-DP's physics guidance, with no learned prior: physics and data
alone (the corner of PIDM-DP's ablation that drops the network).

Each trial minimises ``methods.variational.weak.WeakConstraintCost`` (observation misfit
at the protocol's noise, DP5 model error of std ``model_error_std`` per step, the
training-range prior on the parameters) over its 1000 states and its parameters, by
L-BFGS (``methods.variational.lbfgs``: batched over trials and restarts, every row its
own problem, so a trial's result never depends on its batch; on one trial it retraces
scipy's L-BFGS-B iterate for iterate, measured on Lorenz-63 validation trials). The
model-error std is relaxed at first and tightened in ``stages`` geometric steps from
``initial_model_error_std`` (a continuation: the loose cost is nearly the smoothing of
the observations, and each stage starts from the last one's minimum), the parameters
held at their starting values for the first ``frozen_stages`` (fitted to the
interpolation, the early residuals would drag them off). Restart 0 starts from the linear
interpolation of the observations and the training-range midpoint; restarts 1.. from
parameters drawn from the prior with the trial's seed, the odd ones with each gap filled
by a DP5 forecast from the observation before it instead of the interpolation. The
restart with the lowest final cost is kept. Nothing is fitted: the method reads no
training data (the training range is part of the system's definition).

What it does, on Lorenz-63 validation trials val[20:32] at the cpu profile (the tuned
q = 0.03, 300 iterations, 3 restarts; 1.59 CPU-s a trajectory): mean RMSE 4.00 against
linear interpolation's 5.75 and enks-aug's 2.35; rho's MAPE 1.2%, beta's 3.0%, sigma's
8.9%. The trials split by regime. On the five that settle on a fixed point it is near the
noise floor (0.74-1.07; at q = 3e-3, 400 iterations of 2 restarts, 0.35-0.63, beside
enks-aug's 0.26-0.64), on the seven chaotic ones it ends in local minima (3.0-9.9; at
q = 3e-3 2.8-11.5, mean 4.48 over all twelve, sigma pulled out of its training range),
whatever the optimiser: from the same start scipy's L-BFGS-B ends at the same cost, and
with the true parameters held fixed, 100-step windows of four chaotic trials end above
interpolation's error on three. At q = 3e-3 the final cost tells them apart: 126-155 on
the fixed-point trials (the observation term about half the observed entries), 256 on the
best chaotic one (RMSE 2.8), 1400-3100 on the others.

Why weak and not strong constraint: the strong-constraint cost of a window of T time
units is a function of its initial state whose Hessian's condition number grows like
``exp(2 lambda_max T)``: measured on a chaotic Lorenz-63 trial, 5e3 at 1 time unit and
1e10 at 8, a rate of 2.0 per time unit, so about 1e43 for the 50 time units (1000 steps)
of a test window (``tests/test_fourdvar.py::test_strong_constraint_cost_roughens_with_window``).
Multiple shooting (the trajectory integrated strongly inside segments of S steps from free
segment starts, the joins penalised with this model-error std) does not rescue it, on the
same val[20:32] from the same start, 600 iterations, q = 3e-3: S = 5 gives mean RMSE
5.49, S = 10 6.69 and S = 20 6.73, against the weak form's 4.34 at that q; the fixed-point trials come out a
little better (0.14-0.33) and the chaotic ones worse (7.3-13.6; S = 10 and 20 worse than
S = 5). So there is no ``4dvar-strong``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pidm_bench.core.interface import Capabilities, Method, ObservationBatch, Reconstruction
from pidm_bench.core.search_space import FloatRange, IntRange

# What ``pidm-bench tune`` searches (docs/tuning.md): the model-error std (the weight of the
# model term is 1 / q^2), the iteration budget and the restarts; the reconstruction cap of
# 2 CPU-s per trajectory bounds the last two.
SEARCH_SPACE: dict[str, Any] = {
    "model_error_std": FloatRange(1e-4, 1e-1, log=True),
    "iterations": IntRange(100, 1000, step=100),
    "restarts": IntRange(1, 3),
}

_SHARED: dict[str, Any] = {
    "model_error_std": 3e-3,
    "initial_model_error_std": 0.3,
    "stages": 4,
    "frozen_stages": 2,
    "prior_width": 0.3,  # prior std per parameter, as a share of its training range (enkf-aug's)
    "memory": 10,
    "gtol": 1e-7,
    "ftol": 1e-12,
    "batch_size": 30,
}


class FourDVar(Method):
    """Weak-constraint 4D-Var over the whole window, states and parameters together."""

    name = "4dvar"
    version = "1"
    capabilities = Capabilities(estimates_parameters=True, needs_torch=True)
    search_space = SEARCH_SPACE
    profiles = {
        "smoke": {**_SHARED, "iterations": 40, "restarts": 2},
        # the best trial of the Lorenz-63 study (docs/tuning.md's procedure, 16 trials on
        # val[0:12]: trial 9, validation score 4.25, 1.56 CPU-s a trajectory; 6 trials over
        # the cap). Lorenz-96's 20 channels cost about 8 ms a trajectory's evaluation
        # against Lorenz-63's 0.7 ms, so 150 iterations of one restart there
        "cpu": {
            **_SHARED,
            "model_error_std": 0.0302,
            "iterations": 300,
            "restarts": 3,
            "per_system": {"lorenz96": {"iterations": 150, "restarts": 1}},
        },
        "paper": {**_SHARED, "iterations": 3000, "restarts": 5},
    }

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        size = int(self.config["batch_size"])
        parts = [
            self._chunk(batch.subset(list(range(i, min(i + size, len(batch))))))
            for i in range(0, len(batch), size)
        ]
        return Reconstruction(
            states=np.concatenate([p.states for p in parts]),
            params=np.concatenate([p.params for p in parts]),
            diagnostics=[d for p in parts for d in p.diagnostics],
        )

    def _initial_params(self, batch: ObservationBatch) -> np.ndarray:
        """(B, R, P) physical: the midpoint, then draws from the prior on each trial's seed."""
        ranges = self.system.ranges("train")
        mid, std = ranges.mean(axis=1), self.config["prior_width"] * (ranges[:, 1] - ranges[:, 0])
        restarts = int(self.config["restarts"])
        draws = [np.random.default_rng(int(s)).standard_normal((restarts - 1, len(mid))) for s in batch.seeds]
        return np.stack([np.vstack([mid, mid + std * d]) for d in draws])

    def _schedule(self) -> list[tuple[float, bool]]:
        """(model-error std, parameters frozen) of each continuation stage: the std falls
        geometrically from ``initial_model_error_std`` to ``model_error_std`` over
        ``stages`` stages, the parameters held at their initial values in the first
        ``frozen_stages``."""
        c = self.config
        stages, final = int(c["stages"]), float(c["model_error_std"])
        stds = np.geomspace(c["initial_model_error_std"], final, stages) if stages > 1 else [final]
        return [(float(q), i < int(c["frozen_stages"])) for i, q in enumerate(stds)]

    def _forecast_fill(self, states: np.ndarray, params: np.ndarray, batch: ObservationBatch) -> np.ndarray:
        """(B, R, L, D) physical: each restart's states with every unobserved step after the
        first observation replaced by one DP5 step of its predecessor under the restart's
        parameters, so each gap starts on a model trajectory from the observation before it."""
        from pidm_bench.science.integrators import dp5_step

        filled = np.repeat(states[:, None], params.shape[1], axis=1)
        for k in range(1, filled.shape[2]):
            advanced = dp5_step(self.system.vector_field, filled[:, :, k - 1], params, batch.dt)
            gap = (batch.mask[:, :k].any(axis=1) & ~batch.mask[:, k])[:, None, None]
            filled[:, :, k] = np.where(gap, advanced, filled[:, :, k])
        return filled

    def _chunk(self, batch: ObservationBatch) -> Reconstruction:
        import torch

        from pidm_bench.methods.interpolation import LinearInterp
        from pidm_bench.methods.variational.lbfgs import minimise
        from pidm_bench.methods.variational.weak import WeakConstraintCost

        c, norm = self.config, batch.normalisation
        b, restarts = len(batch), int(c["restarts"])
        interpolated = LinearInterp(self.system).reconstruct(batch).states
        params0 = self._initial_params(batch)
        odd = (np.arange(restarts) % 2 == 1)[None, :, None, None]
        states0 = np.where(odd, self._forecast_fill(interpolated, params0, batch), interpolated[:, None])
        initial_states = norm.normalise_states(states0.reshape(b * restarts, *interpolated.shape[1:]))
        initial_params = norm.normalise_params(params0)
        cost = WeakConstraintCost.from_batch(
            self.system,
            norm,
            batch.dt,
            np.repeat(batch.y_norm, restarts, axis=0),
            np.repeat(batch.mask, restarts, axis=0),
            batch.noise_std_norm,
            float(c["model_error_std"]),
            float(c["prior_width"]),
        )
        z0 = cost.pack(
            torch.as_tensor(initial_states),
            torch.as_tensor(initial_params.reshape(b * restarts, -1)),
        )
        result = None
        schedule = self._schedule()
        for q, frozen in schedule:
            cost.model_error_std, cost.freeze_params = q, frozen
            stage = minimise(
                cost.value_and_grad,
                z0 if result is None else result.z,
                int(c["iterations"]) // len(schedule),
                memory=int(c["memory"]),
                gtol=float(c["gtol"]),
                ftol=float(c["ftol"]),
            )
            if result is not None:
                stage.iterations += result.iterations
                stage.evaluations += result.evaluations
            result = stage
        final = result.f.reshape(b, restarts)
        final = torch.where(torch.isfinite(final), final, torch.inf)
        best = final.argmin(dim=1)
        chosen = torch.arange(b) * restarts + best
        with torch.no_grad():
            states, params = cost.physical(result.z[chosen])
            terms = cost.terms(result.z[chosen], chosen)
        diagnostics = [
            {
                "final_cost": float(result.f[r]),
                "observation_cost": float(terms["observation"][i]),
                "model_cost": float(terms["model"][i]),
                "prior_cost": float(terms["prior"][i]),
                "iterations": int(result.iterations[r]),
                "evaluations": int(result.evaluations[r]),
                "converged": bool(result.converged[r]),
                "restart": int(best[i]),
                "restart_costs": [float(v) for v in final[i]],
            }
            for i, r in enumerate(chosen.tolist())
        ]
        return Reconstruction(states=states.numpy(), params=params.numpy(), diagnostics=diagnostics)

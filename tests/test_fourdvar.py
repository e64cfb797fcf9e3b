"""4D-Var (methods/variational): the weak-constraint cost and its autograd gradient, the
residual it shares with PIDM-DP, the batched L-BFGS (rows independent, the minimum found),
the method on Lorenz-63 validation trials (never the test files) against the floors, its
conformance, why the strong-constraint form over the whole window is not offered, and the
cycled strong-constraint twin against DAPPER's published score."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest
import torch

from pidm_bench.core.kinds import PROCESS
from pidm_bench.data.api import load_validation_trials
from pidm_bench.data.batching import make_batch
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.execution.conformance import check_plugin
from pidm_bench.methods.common import residual
from pidm_bench.methods.ensemble.twin import bocquet_sakov2013_lorenz96
from pidm_bench.methods.interpolation import LinearInterp
from pidm_bench.methods.pidm_dp import guidance
from pidm_bench.methods.variational import weak
from pidm_bench.methods.variational.lbfgs import minimise
from pidm_bench.methods.variational.method import FourDVar
from pidm_bench.methods.variational.twin import var4d_twin
from pidm_bench.science.integrators import dp5_step
from pidm_bench.systems import get_system
from pidm_bench.tuning import rmse_per_trial

LORENZ = get_system("lorenz63")
TRIALS = [20, 21, 22, 23]  # val[20:24], after the learned methods' early-stopping share


@lru_cache(maxsize=1)
def _validation():
    return load_validation_trials("lorenz63")


def _cost(length: int = 30, q: float = 0.01) -> tuple[weak.WeakConstraintCost, torch.Tensor]:
    """The cost of the first ``length`` steps of two validation trials and a point near them."""
    ts = _validation()
    batch = make_batch(ts, TRIALS[:2])
    cost = weak.WeakConstraintCost.from_batch(
        LORENZ, batch.normalisation, batch.dt, batch.y_norm[:, :length], batch.mask[:, :length],
        batch.noise_std_norm, q, 0.3,
    )  # fmt: skip
    rng = np.random.default_rng(0)
    states = batch.normalisation.normalise_states(ts.states[TRIALS[:2], :length])
    params = batch.normalisation.normalise_params(ts.params[TRIALS[:2]])
    z = cost.pack(
        torch.as_tensor(states + 0.05 * rng.standard_normal(states.shape)),
        torch.as_tensor(params + 0.1 * rng.standard_normal(params.shape)),
    )
    return cost, z


def test_gradient_matches_central_differences():
    cost, z = _cost()
    rows = torch.arange(2)
    _, grad = cost.value_and_grad(z, rows)
    n_states = 30 * 3
    for i in [0, 7, 44, n_states - 1, n_states, n_states + 1, n_states + 2]:  # states and all 3 parameters
        h = 1e-6
        up, down = z.clone(), z.clone()
        up[:, i] += h
        down[:, i] -= h
        numeric = (cost(up, rows) - cost(down, rows)) / (2 * h)
        np.testing.assert_allclose(grad[:, i].numpy(), numeric.numpy(), rtol=1e-5, atol=1e-5)


def test_model_term_is_pidm_dps_physics_residual():
    """One function object, and the model term is PIDM-DP's residual (its MSE) rescaled."""
    assert guidance.physics_residual is residual.physics_residual
    assert weak.one_step_residual is residual.one_step_residual
    cost, z = _cost(q=0.02)
    unit = Normalisation(-np.ones(3), np.ones(3), cost.normalisation.param_min, cost.normalisation.param_max)
    cost.normalisation = unit  # half-width 1: the model term is in physical units
    states, params = cost.physical(z)
    mse = guidance.physics_residual(states, params, LORENZ, 0.05)
    expected = 0.5 * mse * (29 * 3) / 0.02**2
    model = cost.terms(z, torch.arange(2))["model"]
    # the normalisation's eps makes the half-width 1 + 5e-9, so the terms agree to 1e-8
    np.testing.assert_allclose(model.numpy(), expected.numpy(), rtol=1e-7)


def _rosenbrock(shift: torch.Tensor):
    def objective(z: torch.Tensor, rows: torch.Tensor):
        with torch.enable_grad():
            z = z.detach().requires_grad_(True)
            x = z - shift[rows]
            f = (100 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1 - x[:, :-1]) ** 2).sum(dim=1)
            (g,) = torch.autograd.grad(f.sum(), z)
        return f.detach(), g

    return objective


def test_lbfgs_finds_each_rows_minimum_independently_of_the_others():
    shift = torch.tensor([[0.0] * 6, [2.0] * 6, [-1.0, 0.0, 1.0, 2.0, 3.0, 4.0]], dtype=torch.float64)
    z0 = torch.zeros(3, 6, dtype=torch.float64)
    together = minimise(_rosenbrock(shift), z0, 500, gtol=1e-10)
    np.testing.assert_allclose(together.z.numpy(), (shift + 1.0).numpy(), atol=1e-5)
    assert together.converged.all()
    alone = minimise(_rosenbrock(shift[2:]), z0[2:], 500, gtol=1e-10)
    assert torch.equal(alone.z[0], together.z[2])
    assert alone.iterations[0] == together.iterations[2]


def test_4dvar_beats_interpolation_and_the_midpoint_on_lorenz63():
    """val[20:24] at 300 iterations, one restart, q = 3e-3 (tighter than the tuned 0.03).
    The three trials that settle on a fixed point (20, 22, 23) land near the truth, well
    below linear interpolation; the chaotic one (21, rho 31.9) ends in a local minimum,
    still no worse than interpolation (the strong-constraint test below says why chaos
    makes the long window hard). rho's error falls well below the midpoint's."""
    ts = _validation()
    batch = make_batch(ts, TRIALS)
    method = FourDVar(
        LORENZ, FourDVar.configure("cpu", LORENZ, {"iterations": 300, "restarts": 1, "model_error_std": 3e-3})
    )
    out = method.reconstruct(batch)
    ours = rmse_per_trial(out.states, ts.states[TRIALS])
    floor = rmse_per_trial(LinearInterp(LORENZ).reconstruct(batch).states, ts.states[TRIALS])
    assert ours.mean() < floor.mean()
    assert np.all(ours[[0, 2, 3]] < 0.75 * floor[[0, 2, 3]]), (ours, floor)
    assert ours[1] < 1.05 * floor[1], (ours, floor)
    rho = ts.params[TRIALS, 1]
    assert np.mean(np.abs(out.params[:, 1] - rho)) < 0.5 * np.mean(np.abs(LORENZ.midpoint_params()[1] - rho))
    good = out.diagnostics[int(np.argmin(ours))]
    # at the optimum the observation term is about half the number of observed entries
    assert 0.3 < good["observation_cost"] / (0.5 * batch.mask[int(np.argmin(ours))].sum() * 3) < 1.5
    assert {"final_cost", "iterations", "restart", "converged"} <= set(good)


def test_restarts_keep_the_lowest_final_cost():
    ts = _validation()
    batch = make_batch(ts, TRIALS[:2])
    method = FourDVar(LORENZ, FourDVar.configure("smoke", LORENZ, {"restarts": 3}))
    for d in method.reconstruct(batch).diagnostics:
        assert d["final_cost"] == min(d["restart_costs"])
        assert d["restart_costs"][d["restart"]] == d["final_cost"]


@pytest.mark.slow  # a worker process that imports torch and loads a test set: tens of seconds
def test_conformance_at_the_smoke_profile():
    problems, notes = check_plugin("4dvar", "lorenz63", "smoke", isolation=PROCESS)
    assert problems == [], problems
    assert any("does not depend on the other trials" in n for n in notes)


def _strong_conditions(trial: int, windows: list[int]) -> list[float]:
    """Condition numbers of the Gauss-Newton Hessian of the strong-constraint cost, every
    step observed, as a function of the initial state (the truth's), for windows of
    ``windows`` DP5 steps of validation trial ``trial``."""
    ts = _validation()
    params = torch.as_tensor(ts.params[trial])

    def step(x: torch.Tensor) -> torch.Tensor:
        return dp5_step(LORENZ.vector_field, x, params, 0.05)

    states = [torch.as_tensor(ts.states[trial, 0])]
    for _ in range(max(windows)):
        states.append(step(states[-1]))
    jacobians = torch.func.vmap(torch.func.jacfwd(step))(torch.stack(states[:-1]))
    tangent = torch.eye(3, dtype=torch.float64)
    gram, conditions = tangent.T @ tangent, []
    for k in range(1, max(windows) + 1):
        tangent = jacobians[k - 1] @ tangent
        gram = gram + tangent.T @ tangent
        if k in windows:
            conditions.append(float(torch.linalg.cond(gram)))
    return conditions


def test_strong_constraint_cost_roughens_with_window():
    """Why no strong-constraint 4dvar over the whole window. On a chaotic validation trial
    (val[21], rho 31.9) the condition number of the strong-constraint Hessian over windows
    of 1, 2, 4 and 8 time units is about 5e3, 2e5, 4e5 and 1e10: it grows like
    exp(2 lambda T), a fitted rate of 2.0 per time unit (lambda about 1), so 1000 steps
    (50 time units) would be about 10^43, far beyond float64's 10^16. On a trial that
    settles on a fixed point (val[20], rho 21.6) it stays below 100: there the long
    window is harmless, and there 4dvar does best."""
    windows = [20, 40, 80, 160]
    logs = np.log(_strong_conditions(21, windows))
    rate = np.polyfit(np.asarray(windows) * 0.05, logs, 1)[0]
    assert rate > 1.5, rate
    assert (logs[-1] + rate * (50 - 8)) / np.log(10) > 30
    assert max(_strong_conditions(20, windows)) < 1e3


def test_cycled_4dvar_twin_against_dapper():
    """Bocquet and Sakov (2013) fig. 4 as DAPPER runs it, lag 1, B = 0.2 I: DAPPER's Var4D
    scores rmse.a 0.46. Ours, shortened to 150 cycles (50 scored after the 20 time units
    of burn-in) of one seed and 3 Gauss-Newton iterations, scores 0.47 (0.457 at DAPPER's
    1000 cycles, two seeds). The band guards the calibration; a larger background variance
    (B = I) must score worse (0.56), and a climatological B (about 13 I) would score 0.65."""
    setup = bocquet_sakov2013_lorenz96(150)
    score = var4d_twin(setup, 1, 0.2, seeds=[0], iterations=3)
    assert 0.41 < score < 0.53, score
    assert var4d_twin(setup, 1, 1.0, seeds=[0], iterations=3) > score + 0.05

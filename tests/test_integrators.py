"""DP5 and RK4 steps against an independent implementation (scipy's explicit RK step with
its own Dormand-Prince tableau), in numpy and torch, their gradients, and their order."""

import numpy as np
import pytest
import torch
from scipy.integrate import RK45, solve_ivp
from scipy.integrate._ivp.rk import rk_step as scipy_rk_step

from pidm_bench.science.integrators import dp5_step, rk4_step
from pidm_bench.systems import SYSTEM_NAMES, get_system

RK4_A = np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]], float)
RK4_B = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])
RK4_C = np.array([0, 0.5, 0.5, 1.0])


def _states(system, n=5, seed=0):
    """States on the attractor scale: points of a short trajectory from the initial box."""
    rng = np.random.default_rng(seed)
    box = np.asarray(system.initial_box)
    p = np.asarray(system.canonical_params)
    x0 = rng.uniform(box[:, 0], box[:, 1])
    sol = solve_ivp(
        lambda t, x: system.vector_field(x, p),
        (0, 5),
        x0,
        t_eval=np.linspace(1, 5, n),
        rtol=1e-8,
        atol=1e-10,
        max_step=0.01,
    )
    return sol.y.T, p


def _scipy_step(system, x, p, h, a, b, c):
    f = lambda t, y: system.vector_field(y, p)  # noqa: E731
    K = np.empty((len(b) + 1, len(x)))
    y_new, _ = scipy_rk_step(f, 0.0, x, f(0.0, x), h, a, b, c, K)
    return y_new


@pytest.mark.parametrize("name", SYSTEM_NAMES)
def test_dp5_and_rk4_match_scipy_to_1e13(name):
    system = get_system(name)
    states, p = _states(system)
    h = 0.05
    for x in states:
        ref_dp5 = _scipy_step(system, x, p, h, RK45.A, RK45.B, RK45.C)
        ref_rk4 = _scipy_step(system, x, p, h, RK4_A, RK4_B, RK4_C)
        scale = max(1.0, float(np.max(np.abs(x))))
        assert np.max(np.abs(dp5_step(system, x, p, h) - ref_dp5)) < 1e-13 * scale
        assert np.max(np.abs(rk4_step(system, x, p, h) - ref_rk4)) < 1e-13 * scale


@pytest.mark.parametrize("name", SYSTEM_NAMES)
def test_torch_matches_numpy_batched_over_trajectories_and_times(name):
    system = get_system(name)
    states, p = _states(system, n=6)
    x = np.stack([states, states[::-1]])  # (2 trajectories, 6 time indices, D)
    params = np.stack([p, p])[:, None, :]
    ref = dp5_step(system, x, params, 0.05)
    out64 = dp5_step(system, torch.tensor(x), torch.tensor(params), 0.05)
    assert np.max(np.abs(out64.numpy() - ref)) < 1e-13 * max(1.0, np.abs(x).max())
    out32 = dp5_step(
        system, torch.tensor(x, dtype=torch.float32), torch.tensor(params, dtype=torch.float32), 0.05
    )
    assert out32.dtype == torch.float32
    np.testing.assert_allclose(out32.numpy(), ref, rtol=1e-4, atol=1e-4 * np.abs(ref).max())


@pytest.mark.parametrize("name", SYSTEM_NAMES)
@pytest.mark.parametrize("step", [dp5_step, rk4_step])
def test_gradcheck_float64(name, step):
    system = get_system(name)
    states, p = _states(system, n=2)
    x = torch.tensor(states, requires_grad=True)
    params = torch.tensor(p[None], requires_grad=True)
    assert torch.autograd.gradcheck(lambda x, q: step(system, x, q, 0.05), (x, params), eps=1e-6, atol=1e-5)


def _observed_order(step, system, x, p, h0):
    """log2 of the local-error ratio when h halves (local error ~ h^(order+1))."""
    f = lambda t, y: system.vector_field(y, p)  # noqa: E731
    errors = []
    for h in (h0, h0 / 2, h0 / 4):
        exact = solve_ivp(f, (0, h), x, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
        errors.append(np.linalg.norm(step(system, x, p, h) - exact))
    return np.log2(errors[0] / errors[1]), np.log2(errors[1] / errors[2])


@pytest.mark.parametrize("step,order", [(dp5_step, 5), (rk4_step, 4)])
def test_observed_local_order(step, order):
    system = get_system("lorenz63")
    states, p = _states(system, n=1)
    slopes = _observed_order(step, system, states[0], p, 0.02)
    assert all(abs(s - (order + 1)) < 0.35 for s in slopes), slopes

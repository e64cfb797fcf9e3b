"""The five systems: one definition serving numpy and torch, batched, with the paper's settings."""

import numpy as np
import pytest
import torch

from pidm_bench.core.errors import UnknownNameError
from pidm_bench.systems import SYSTEM_NAMES, SYSTEMS, get_system


def test_five_systems_with_paper_dimensions():
    dims = {s.name: (s.state_dim, s.param_dim) for s in SYSTEMS.values()}
    assert dims == {
        "lorenz63": (3, 3),
        "rossler": (3, 3),
        "hyper5d": (5, 3),
        "lorenz96": (20, 1),
        "rabinovich_fabrikant": (3, 2),
    }
    assert {s.name: s.lambda_base for s in SYSTEMS.values()} == {
        "lorenz63": 2.0,
        "rossler": 2.0,
        "hyper5d": 1.5,
        "lorenz96": 0.1,
        "rabinovich_fabrikant": 0.5,
    }


def test_unknown_system_is_one_line_listing_valid_names():
    with pytest.raises(UnknownNameError) as err:
        get_system("lorenz64")
    message = str(err.value)
    assert "\n" not in message and "lorenz64" in message
    assert all(name in message for name in SYSTEM_NAMES)


@pytest.mark.parametrize("name", SYSTEM_NAMES)
def test_numpy_and_torch_agree_batched_with_broadcast_parameters(name):
    system = get_system(name)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 7, system.state_dim))
    p = rng.uniform(*system.ranges("id").T, size=(4, 1, system.param_dim))
    f_np = system.vector_field(x, p)
    f_t = system.vector_field(torch.tensor(x), torch.tensor(p))
    assert f_np.shape == x.shape and tuple(f_t.shape) == x.shape
    np.testing.assert_allclose(f_t.numpy(), f_np, rtol=1e-14, atol=1e-12)
    single = np.stack([system.vector_field(x[1, 3], p[1, 0])])
    np.testing.assert_allclose(single[0], f_np[1, 3], rtol=1e-14)


def test_lorenz_equilibria_are_zeros_of_the_field():
    system = get_system("lorenz63")
    sigma, rho, beta = system.canonical_params
    c = np.sqrt(beta * (rho - 1))
    for eq in ([0, 0, 0], [c, c, rho - 1], [-c, -c, rho - 1]):
        np.testing.assert_allclose(
            system.vector_field(np.array(eq, float), np.array([sigma, rho, beta])), 0, atol=1e-12
        )


def test_lorenz96_is_the_periodic_ring():
    system = get_system("lorenz96")
    x = np.arange(20, dtype=float)
    dx = system.vector_field(x, np.array([8.0]))
    j = 0  # x_{j+1}=1, x_{j-2}=18, x_{j-1}=19
    assert dx[j] == pytest.approx((1 - 18) * 19 - 0 + 8)

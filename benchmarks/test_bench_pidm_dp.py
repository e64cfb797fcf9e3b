"""PIDM-DP's cost at the ``cpu`` profile's network size (the 16/32/64 U-Net; untrained
weights time the same as trained ones) on Lorenz-63, one batch of 16 trials x 1000 steps as
the runner batches them, on one thread:

* ``unet_forward``: eps_theta(x_t, t), what every sampler step costs at least;
* ``guidance_backward``: what a guided step adds: the forward with the input tracked,
  x0-hat, the guidance loss (data misfit and the DP5 physics residual) and its gradient with
  respect to x_t through the network (the sampler's ``_guidance``, gradient clipping aside);
* ``sampler_steps``: 5 steps of the guided strided sampler itself, noise draws included;
* ``train_step``: one AdamW step of the epsilon loss on a training batch of 16;
* ``matmul_one_core``: a 2048^3 float32 matmul, the machine's reference.

Each records its FLOP count (``torch.utils.flop_counter.FlopCounterMode``: matmuls,
convolutions and attention, backward included, elementwise work not counted) and the
achieved GFLOP/s beside one core's float32 peak measured in the same session
(``extra_info``). The counter's module tracker cannot follow ``torch.autograd.grad`` (the
sampler's call), so the gradient here is ``backward(inputs=[x])``: the same operations.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from pidm_bench.methods.common.torch_utils import optimiser_step, torch_generator
from pidm_bench.methods.pidm_dp.config import sampler_settings
from pidm_bench.methods.pidm_dp.diffusion import Schedule, predict_x0
from pidm_bench.methods.pidm_dp.guidance import GuidanceLoss, physics_weight
from pidm_bench.methods.pidm_dp.method import PIDMDP, build_network
from pidm_bench.methods.pidm_dp.sampler import GuidedSampler
from pidm_bench.methods.pidm_dp.training import eps_loss, joint_tensor

SYSTEM = "lorenz63"
BATCH = 16  # the cpu profile's batch (training and the runner's reconstruction batches)
T_MID = 500  # a step half-way through the reverse process: physics weight lambda_base / 2
SAMPLER_STEPS = 5


def count_flops(fn) -> int:
    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


@pytest.fixture(scope="module")
def pidm(problem):
    p = problem(SYSTEM)
    config = PIDMDP.configure("cpu", p.system)
    channels = p.system.state_dim + p.system.param_dim
    torch.manual_seed(0)
    net = build_network(config, channels)
    schedule = Schedule(int(config["T"]), float(config["beta_start"]), float(config["beta_end"]))
    batch = p.batch(BATCH)
    loss = GuidanceLoss.from_observations(
        p.system,
        p.normalisation,
        batch.dt,
        batch.y_norm,
        batch.mask,
        float(config["w_data"]),
        config["data_reduction"],
    )
    x = torch.randn(BATCH, channels, batch.mask.shape[1], generator=torch_generator(0))
    return p, config, net, schedule, batch, loss, x


@pytest.mark.benchmark(group="pidm-dp")
def test_matmul_one_core(benchmark, report, peak_gflops) -> None:
    n = 2048
    a, b = torch.randn(n, n), torch.randn(n, n)
    benchmark(torch.matmul, a, b)
    report.flops(2 * n**3, peak_gflops)


@pytest.mark.benchmark(group="pidm-dp")
def test_unet_forward(benchmark, report, peak_gflops, pidm) -> None:
    _, _, net, _, _, _, x = pidm
    net.eval().requires_grad_(False)
    t = torch.full((len(x),), T_MID, dtype=torch.long)

    def forward() -> torch.Tensor:
        with torch.no_grad():
            return net(x, t)

    flops = count_flops(forward)
    out = benchmark(forward)
    assert out.shape == x.shape
    report.flops(flops, peak_gflops)
    report.per(len(x), "trial")


def guidance_step(pidm):
    """The guidance computation of one sampler step at t = T_MID, as a function of nothing."""
    p, config, net, schedule, _, loss, x = pidm
    net.eval().requires_grad_(False)
    t = torch.full((len(x),), T_MID, dtype=torch.long)
    abar = schedule.coefficient("abar", T_MID)
    lam = physics_weight(float(p.system.lambda_base), T_MID, schedule.T)

    def guided() -> torch.Tensor:
        x_in = x.detach().requires_grad_(True)
        x0 = predict_x0(x_in, net(x_in, t), abar, config["clamp"])
        total, _ = loss.total(x0, lam)
        total.sum().backward(inputs=[x_in])
        return x_in.grad

    return guided


@pytest.mark.benchmark(group="pidm-dp")
def test_guidance_backward(benchmark, report, peak_gflops, pidm) -> None:
    guided = guidance_step(pidm)
    flops = count_flops(guided)
    g = benchmark(guided)
    assert g.shape == pidm[-1].shape and bool(torch.isfinite(g).all())
    report.flops(flops, peak_gflops)
    report.per(len(g), "trial")


@pytest.mark.benchmark(group="pidm-dp")
def test_sampler_steps(pedantic, report, peak_gflops, pidm) -> None:
    """FLOPs: SAMPLER_STEPS times the guidance step's count (the counter cannot follow the
    sampler's ``autograd.grad``: under it the guidance fails and the sampler falls back to
    unguided steps, so the sampler is not run under the counter)."""
    p, config, net, schedule, batch, loss, x = pidm
    net.eval().requires_grad_(False)
    settings = sampler_settings({**config, "steps": SAMPLER_STEPS}, p.system)
    sampler = GuidedSampler(net, schedule, settings)

    def sample():
        generators = [torch_generator(int(s)) for s in batch.seeds]
        return sampler.sample(tuple(x.shape[1:]), generators, loss)

    flops = SAMPLER_STEPS * count_flops(guidance_step(pidm))
    result = pedantic(sample, rounds=5, warmup_rounds=1)
    assert result.x0.shape == x.shape
    assert not result.counts["guidance_fallbacks"].any(), "every timed step was a guided one"
    report.flops(flops, peak_gflops)
    report.per(SAMPLER_STEPS, "step")
    report.benchmark.extra_info["trials"] = len(x)


@pytest.mark.benchmark(group="pidm-dp")
def test_train_step(benchmark, report, peak_gflops, pidm) -> None:
    p, config, _, schedule, _, _, _ = pidm
    torch.manual_seed(0)
    net = build_network(config, p.system.state_dim + p.system.param_dim).train()
    optimiser = torch.optim.AdamW(net.parameters(), lr=config["lr"], weight_decay=config["weight_decay"])
    train = p.train
    x0 = joint_tensor(p.states[train][:BATCH], p.params[train][:BATCH], p.normalisation)
    gen = torch_generator(1)
    t = torch.randint(0, schedule.T, (len(x0),), generator=gen)
    noise = torch.randn(x0.shape, generator=gen)

    def step() -> float:  # the training loop's own step, gradient clipping included
        return optimiser_step(net, optimiser, eps_loss(net, schedule, x0, t, noise), config["grad_clip"])

    flops = count_flops(step)
    loss = benchmark(step)
    assert np.isfinite(loss)
    report.flops(flops, peak_gflops)
    report.per(len(x0), "trajectory")

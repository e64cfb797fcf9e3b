"""Speed of PIDM-DP on CPU: training throughput and reconstruction time per trajectory for
the full DDPM sampler and the strided sampler, at the ``cpu`` profile's network size.

Plain script (no dataset needed; untrained weights time the same as trained ones):

    python benchmarks/bench_pidm_dp.py [--system lorenz63] [--trials 30] [--threads 2] \
        [--set widths=[32,64,128]]

Targets of the ``cpu`` profile on 2 cores: training about 5 minutes per system and
reconstructing 30 trials in about a minute with the strided sampler.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
import torch
from pidm_bench.methods.common.torch_utils import optimiser_step, torch_generator
from pidm_bench.methods.pidm_dp.config import sampler_settings
from pidm_bench.methods.pidm_dp.diffusion import Schedule
from pidm_bench.methods.pidm_dp.guidance import GuidanceLoss
from pidm_bench.methods.pidm_dp.method import PIDMDP, build_network
from pidm_bench.methods.pidm_dp.sampler import GuidedSampler
from pidm_bench.methods.pidm_dp.training import eps_loss
from pidm_bench.methods.pidm_dp.unet import count_parameters

from pidm_bench.cli import parse_overrides
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.systems import get_system

L = 1000
WARMUP_STEPS = 5


def _normalisation(system) -> Normalisation:
    box = np.asarray(system.initial_box, dtype=float)
    ranges = system.ranges("id")
    return Normalisation(2 * box[:, 0] - 5, 2 * box[:, 1] + 5, ranges[:, 0], ranges[:, 1])


def bench(
    system_name: str, profile: str, trials: int, ddpm_steps: int, train_steps: int, overrides: dict[str, Any]
) -> None:
    system = get_system(system_name)
    config = PIDMDP.configure(profile, system, overrides)
    channels = system.state_dim + system.param_dim
    net = build_network(config, channels)
    schedule = Schedule(config["T"], config["beta_start"], config["beta_end"])
    print(f"{system_name} {profile}: {count_parameters(net)} parameters, threads {torch.get_num_threads()}")

    optimiser = torch.optim.AdamW(net.parameters(), lr=config["lr"], weight_decay=config["weight_decay"])
    x0 = torch.rand(config["batch_size"], channels, L) * 2 - 1

    def train_step() -> None:  # the training loop's own step, clipping included
        loss = eps_loss(net, schedule, x0, torch.randint(0, config["T"], (len(x0),)), torch.randn_like(x0))
        optimiser_step(net, optimiser, loss, config["grad_clip"])

    for _ in range(WARMUP_STEPS):  # the first steps allocate, and would overstate the cost
        train_step()
    start = time.perf_counter()
    for _ in range(train_steps):
        train_step()
    per_step = (time.perf_counter() - start) / train_steps
    epoch = per_step * int(np.ceil(config["n_train"] / config["batch_size"]))
    print(
        f"  train: {per_step:.3f} s per batch of {len(x0)}; {epoch:.0f} s per epoch of "
        f"{config['n_train']}; {config['epochs']} epochs ~ {epoch * config['epochs'] / 60:.1f} min"
    )

    net.eval().requires_grad_(False)
    rng = np.random.default_rng(0)
    mask = rng.random((trials, L)) < 0.1
    y = np.where(mask[..., None], rng.uniform(-1, 1, (trials, L, system.state_dim)), np.nan)
    loss = GuidanceLoss.from_observations(system, _normalisation(system), 0.05, y, mask)
    gens = [torch_generator(i) for i in range(trials)]
    strided = sampler_settings(config, system)
    for label, settings, scale in (
        (f"{strided.kind} sampler, {strided.steps} steps (the profile's own)", strided, 1.0),
        (
            f"ddpm ({ddpm_steps} of {config['T']} steps timed)",
            sampler_settings({**config, "sampler": "strided", "steps": ddpm_steps}, system),
            config["T"] / ddpm_steps,
        ),
    ):
        start = time.perf_counter()
        GuidedSampler(net, schedule, settings).sample((channels, L), gens, loss)
        seconds = (time.perf_counter() - start) * scale
        note = " (extrapolated to all T steps)" if scale != 1.0 else ""
        print(
            f"  reconstruct, {label}: {seconds:.1f} s for {trials} trials = "
            f"{seconds / trials:.2f} s per trial{note}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="lorenz63")
    parser.add_argument("--profile", default="cpu")
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--ddpm-steps", type=int, default=20, help="DDPM steps actually timed")
    parser.add_argument(
        "--train-steps", type=int, default=50, help=f"training steps timed (after {WARMUP_STEPS} untimed)"
    )
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a profile override")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    overrides = parse_overrides(args.set)
    bench(args.system, args.profile, args.trials, args.ddpm_steps, args.train_steps, overrides)


if __name__ == "__main__":
    main()

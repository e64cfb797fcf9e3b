"""Profiles of PIDM-DP and the switches between the paper's text and the paper's code.

Training keys (they alone determine the trained network, see ``TRAINING_KEYS``):
``widths`` encoder widths (paper 64/128/256), ``time_dim`` (128), ``heads`` (4), ``skip``
('add': the text's additive skips; 'concat': the code's), ``T``/``beta_start``/``beta_end``
(1000, 1e-4, 0.02), ``n_train``/``n_val`` trajectories used (900/100), ``epochs`` (80),
``batch_size`` (32), ``lr`` (2e-4), ``weight_decay`` (1e-5), ``min_lr`` (1e-6),
``grad_clip`` (1.0), ``patience`` (15), ``max_train_seconds`` (a wall-clock budget; None
in ``paper``), ``seed`` (42).

Sampling keys: ``sampler`` ('ddpm': all T steps, Algorithm 1; 'strided': ``steps``
evenly spaced DDIM-type steps with ``eta``, the acceleration the paper proposes in its
cost section), ``lambda_base`` (None: the system's Appendix B value; set it to override,
e.g. for the ablation), ``w_data`` (150), ``g_thresh`` (0.15), ``guidance_scale``
(multiplier of the clipped step; None: T / number of steps), ``clamp`` (3.0),
``param_median_steps`` (300: the reported estimate is the median of the first 300 steps
of the parameter channels; the pooled mean over all steps is in the diagnostics),
``posterior_samples`` (1: the draws per trial returned as samples, see method.py),
``grad_through_network`` (True: the text's gradient through eps_theta; False treats eps
as constant, cheaper), ``progress``.

Text vs code (defaults = the text; ``PAPER_CODE`` holds the code's behaviour):

=====================  ====================================  ==================================
key                    paper text (default)                  paper code
=====================  ====================================  ==================================
``guidance_point``     'current': grad w.r.t. x_t of the     'next': x0-hat re-predicted from
                       current step's x0-hat                 x_{t-1} with the previous t
``phy_cutoff``         1e4: zero gradient if the physics     None: no such rule
                       MSE > 1e4 (L_phy > log(1 + 1e4))
``ddpm_step``          'text': mean from eps, var beta_t     'code': posterior mean from the
                                                             clamped x0-hat, posterior var
``data_reduction``     'time': 1/|O| sum_k ||x_k - y_k||^2   'entry': mean over observed entries
``requires_physics``   False: data guidance also where       True: no guidance at all where
                       lambda(t) = 0 (pure-ai keeps data)    lambda(t) = 0 (Algorithm 1 line 8)
``skip``               'add'                                 'concat' (2.94M parameters)
=====================  ====================================  ==================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pidm_bench.core.search_space import Choice, FloatRange, IntRange
from pidm_bench.systems import System


@dataclass(frozen=True)
class SamplerSettings:
    """How to sample (see config.py for the meaning and source of each value).

    ``kind`` 'ddpm' (all T steps) or 'strided' (``steps`` evenly spaced steps, DDIM-type
    with ``eta``); ``guided`` False gives the unguided DDPM prior; ``lambda_base`` the
    physics weight; ``g_thresh`` the per-step clip; ``scale`` multiplies the clipped
    gradient (None: T / number of steps, so a strided sampler moves as far in total as
    the full one); ``phy_cutoff`` zeroes the gradient where the physics MSE (the residual inside L_phy's
    log1p; L_phy itself never reaches 1e4) exceeds it (None: off);
    ``requires_physics`` skips all guidance where lambda(t) = 0 (Algorithm 1 line 8,
    which switches the data term off with the physics); ``through_network`` False treats
    eps as a constant in the gradient (cheaper, d x0-hat / d x_t = 1 / sqrt(abar_t)).
    """

    kind: str = "ddpm"
    steps: int = 1000
    eta: float = 1.0
    guided: bool = True
    lambda_base: float = 1.0
    g_thresh: float = 0.15
    scale: float | None = None
    clamp: float | None = 3.0
    point: str = "current"
    phy_cutoff: float | None = 1e4
    ddpm_mode: str = "text"
    requires_physics: bool = False
    through_network: bool = True


TRAINING_KEYS = (
    "widths",
    "time_dim",
    "heads",
    "skip",
    "T",
    "beta_start",
    "beta_end",
    "n_train",
    "n_val",
    "epochs",
    "batch_size",
    "lr",
    "weight_decay",
    "min_lr",
    "grad_clip",
    "patience",
    "max_train_seconds",
    "seed",
)

PAPER_CODE: dict[str, Any] = {
    "guidance_point": "next",
    "phy_cutoff": None,
    "ddpm_step": "code",
    "data_reduction": "entry",
    "requires_physics": True,
    "skip": "concat",
}

_PAPER: dict[str, Any] = {
    # training (paper Table "Training hyperparameters", section 4.3)
    "widths": [64, 128, 256],
    "time_dim": 128,
    "heads": 4,
    "skip": "add",
    "T": 1000,
    "beta_start": 1e-4,
    "beta_end": 0.02,
    "n_train": 900,
    "n_val": 100,
    "epochs": 80,
    "batch_size": 32,
    "lr": 2e-4,
    "weight_decay": 1e-5,
    "min_lr": 1e-6,
    "grad_clip": 1.0,
    "patience": 15,
    "max_train_seconds": None,
    "seed": 42,
    # sampling (Algorithm 1, eqs. x0hat - safe_grad, Appendix B)
    "sampler": "ddpm",
    "steps": 1000,
    "eta": 1.0,
    "lambda_base": None,
    "w_data": 150.0,
    "g_thresh": 0.15,
    "guidance_scale": None,
    "clamp": 3.0,
    "guidance_point": "current",
    "phy_cutoff": 1e4,
    "ddpm_step": "text",
    "data_reduction": "time",
    "requires_physics": False,
    "grad_through_network": True,
    "param_median_steps": 300,
    # draws per trial returned as samples (method.py): 1 keeps the single draw of the paper
    "posterior_samples": 1,
    "progress": True,
}

# The leaderboard profile: the best in-cap trial of the Lorenz-63 study (docs/tuning.md,
# leaderboard/tuning/pidm-dp-lorenz63.json: trial 8, validation score 4.41, 267 CPU-s of
# training, 0.99 CPU-s per reconstruction on one core), carried to the other systems.
_CPU: dict[str, Any] = {
    **_PAPER,
    "widths": [16, 32, 64],
    "time_dim": 64,
    "n_val": 50,
    # epochs, not a wall clock, fix the cached network (the cache key is the configuration)
    "epochs": 30,
    "batch_size": 16,
    "lr": 8.07e-3,
    "max_train_seconds": None,
    "sampler": "strided",
    "steps": 125,
    "eta": 1.0,
    # The output 1x1 convolution maps widths[0] features to the channels at every time
    # index, so widths[0] below the channel count caps the rank of eps_theta: Lorenz-96's
    # 21 channels through 16 features left a validation eps-MSE of 0.41 (0.03-0.06 for the
    # other systems) and samples no better than noise. 24 is the smallest multiple of the
    # 8 GroupNorm groups above 21. Only the budget-bound knobs are adapted to its cost
    # (docs/tuning.md): the epochs and steps that keep it within the caps.
    "per_system": {"lorenz96": {"widths": [24, 48, 96], "epochs": 15, "steps": 75}},
}

_SMOKE: dict[str, Any] = {
    **_PAPER,
    "widths": [8, 16, 16],
    "time_dim": 16,
    "heads": 2,
    "n_train": 16,
    "n_val": 8,
    "epochs": 2,
    "batch_size": 8,
    "sampler": "strided",
    "steps": 8,
    "progress": False,
}

PROFILES: dict[str, dict[str, Any]] = {"smoke": _SMOKE, "cpu": _CPU, "paper": _PAPER}

# What ``pidm-bench tune`` searches (docs/tuning.md): the optimiser and budget, the network's
# widths and the sampler's steps. lambda_base, w_data, g_thresh and the rest of the guidance
# define the paper's method and stay as the paper fixes them. The epoch and step ranges are
# sized to the caps (300 CPU-s of training, 2 CPU-s per reconstruction on one core): the
# 16/32/64 network trains about 25 epochs of batch 16 in 300 s and samples about 200 steps
# in 2 s; Lorenz-96's wider network costs about 1.7 times as much per epoch and step.
SEARCH_SPACE: dict[str, Any] = {
    "lr": FloatRange(3e-4, 1e-2, log=True),
    "widths": Choice([[16, 32, 64], [24, 48, 96], [32, 64, 128]]),
    "epochs": IntRange(5, 30, step=5),
    "batch_size": Choice([8, 16, 32]),
    "steps": IntRange(50, 200, step=25),
    "per_system": {
        # the first width must cover Lorenz-96's 21 channels (see the cpu profile)
        "lorenz96": {
            "widths": Choice([[24, 48, 96], [32, 64, 128]]),
            "epochs": IntRange(4, 20, step=2),
            "steps": IntRange(25, 125, step=25),
        }
    },
}


def sampler_settings(config: dict[str, Any], system: System, guided: bool = True) -> SamplerSettings:
    """The sampler of a configuration, the system's lambda_base unless the config sets one."""
    lam = config["lambda_base"]
    return SamplerSettings(
        kind=config["sampler"],
        steps=int(config["steps"]),
        eta=float(config["eta"]),
        guided=guided,
        lambda_base=float(system.lambda_base if lam is None else lam),
        g_thresh=float(config["g_thresh"]),
        scale=config["guidance_scale"],
        clamp=config["clamp"],
        point=config["guidance_point"],
        phy_cutoff=config["phy_cutoff"],
        ddpm_mode=config["ddpm_step"],
        requires_physics=bool(config["requires_physics"]),
        through_network=bool(config["grad_through_network"]),
    )

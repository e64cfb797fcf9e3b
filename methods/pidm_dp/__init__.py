"""PIDM-DP (paper section 4): a DDPM over the joint state + parameter tensor, sampled with
differentiable Dormand-Prince physics guidance and sparse-observation data guidance.

Modules: ``unet`` (the 1D temporal U-Net), ``diffusion`` (schedule and reverse steps),
``guidance`` (the guidance loss and the safe clipped gradient), ``sampler`` (the guided
reverse loop batched over trials), ``training`` (the epsilon-prediction fit), ``config``
(profiles and the paper-text vs paper-code switches), ``method`` (the three built-in
methods ``pidm-dp``, ``pure-ai`` and ``ddpm-prior``).
"""

"""SDA (Rozet and Louppe 2023) as a built-in method: the local score network (``network``),
the diffusion and posterior sampler (``posterior``) and the method (``method``)."""

from pidm_bench.methods.sda.method import SDA

__all__ = ["SDA"]

"""CSDI (Tashiro et al. 2021) as a built-in method: the network (``model``), the diffusion
and windowing (``diffusion``) and the method (``method``)."""

from pidm_bench.methods.csdi.method import CSDI

__all__ = ["CSDI"]

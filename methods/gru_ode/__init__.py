"""``gru-ode``: a GRU-ODE-Bayes filter (see methods.gru_ode.method)."""

from pidm_bench.methods.gru_ode.method import GRUODE

__all__ = ["GRUODE"]

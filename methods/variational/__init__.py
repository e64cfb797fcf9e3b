"""Variational data assimilation through the benchmark's differentiable DP5 step: the
weak-constraint 4D-Var cost (``weak``), a batched L-BFGS whose rows are independent
problems (``lbfgs``), the ``4dvar`` method (``method``), and the cycled strong-constraint
4D-Var twin experiment that calibrates it against published scores (``twin``)."""

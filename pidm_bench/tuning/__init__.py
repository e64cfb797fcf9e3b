"""Tuning on validation only, never the frozen test files.

* ``validation``: the cpu-profile fit (or cached model), the held-out validation trials
  and the per-trial RMSE, shared by the tuner and the scripts under ``benchmarks/``;
* ``space``: the search-space specs a method declares (``Method.search_space``);
* ``budget``: the per-trial CPU-time caps and the epoch monitor that prunes;
* ``study``: one optuna study per (method, system) and its JSON record.

``pidm-bench tune`` (``pidm_bench.cli.tune``) runs a study from the command line.

The modules that need optuna import it themselves, so importing this package does not.
"""

from pidm_bench.tuning.validation import fitted_cpu_method, held_out_trials, rmse_per_trial, validation_score

__all__ = ["fitted_cpu_method", "held_out_trials", "rmse_per_trial", "validation_score"]

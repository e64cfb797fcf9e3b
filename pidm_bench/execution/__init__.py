"""Execution: running methods on the frozen trials. A run's specification, the scheduler
over (method, system) tasks, the per-condition trial loop, the observation sweep, the
conformance check of a plugin, the dynamics cards' pool, and the Python API
(``pidm_bench.evaluate``) over all of them."""

"""Calibration cases: the data-assimilation methods on published twin experiments, one
file per experiment (DAPPER's style), each declaring its setup, the literature's scores
with their source, and pass bands (``pidm_bench.core.calibration.CalibrationCase``),
registered in the ``pidm_bench.calibration`` entry-point group and run by
``pidm-bench calibrate``. The twins themselves are ``methods.ensemble.twin``."""

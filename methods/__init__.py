"""The built-in methods of pidm-bench, registered through the same ``pidm_bench.methods``
entry-point group a plugin uses (see pyproject.toml)."""

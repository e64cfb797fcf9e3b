"""The frozen test sets (Parquet) and their manifest: data only, installed as ``pidm_bench.datasets``
so that an installed package finds them from any folder (``docs/data.md`` is their data card)."""

"""The store: what the harness keeps on disk and how it is validated. Trial records and
their schema, saved reconstructions, trained models (the cache and the shipped
checkpoints), dynamics cards, provenance, and submission bundles."""

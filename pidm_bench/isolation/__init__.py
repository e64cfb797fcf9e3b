"""Running methods apart from the truth: each method in a worker process of its own (or,
with ``--sandbox``, under bubblewrap), speaking to the harness over a pickle-free wire."""

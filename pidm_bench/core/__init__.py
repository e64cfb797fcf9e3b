"""The core: what every other layer builds on and a plugin implements. The method
interface, the registry that finds methods, the search spaces they declare, the suite's
errors and closed vocabularies, the held-out-data tripwire, and array helpers shared by
numpy and torch code. Imports nothing of the layers above it at run time."""

"""Datasets: generation, observation protocols, frozen files, manifest and the data API."""

from pidm_bench.data.api import TrainingSet, load_test_set, load_training_set
from pidm_bench.data.normalisation import Normalisation
from pidm_bench.data.protocols import DEFAULT_PROTOCOL, Protocol, get_protocol
from pidm_bench.data.store import TestSet

__all__ = [
    "DEFAULT_PROTOCOL",
    "Normalisation",
    "Protocol",
    "TestSet",
    "TrainingSet",
    "get_protocol",
    "load_test_set",
    "load_training_set",
]

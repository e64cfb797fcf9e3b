"""Methods that break every rule of the interface, on purpose: the fixtures of the suite's
fault-injection tests (``tests/test_integrity.py``). Never install this outside a test."""

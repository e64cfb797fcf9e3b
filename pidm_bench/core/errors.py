"""The suite's error types. Every message is one line that names the problem and the fix."""


class BenchError(Exception):
    """A user-facing error: the CLI prints its message on one line and exits non-zero."""


class UnknownNameError(BenchError, KeyError):
    """A system, method, protocol or profile name that is not registered."""

    def __init__(self, kind: str, name: str, valid: list[str]):
        self.kind, self.name, self.valid = kind, name, sorted(valid)
        super().__init__(f"unknown {kind} {name!r}; valid {kind}s: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return self.args[0]


class DatasetError(BenchError):
    """A dataset file that is missing, corrupted or edited."""


class ConfigError(BenchError):
    """A configuration override the method does not have, or of the wrong type."""

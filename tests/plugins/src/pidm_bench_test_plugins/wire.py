"""Methods that forge their worker's replies: they find the worker's own end of the wire
and write to it themselves, in the middle of ``reconstruct``, what no honest worker sends.

``how`` is deep (a header nested 100000 levels), huge (one array frame of ``mb`` MB,
streamed in chunks, so the plugin itself never holds it), many (``frames`` array frames of
``mb`` MB each, every one small, all of them together too large) or lying (a ``.npy``
header claiming a trillion floats over a frame of a few bytes); on the trial whose key is
``on`` (every trial when None). Other trials return the held observations."""

from __future__ import annotations

import gc
import json
import os
import struct

import numpy as np

from pidm_bench.core.interface import Method, ObservationBatch, Reconstruction
from pidm_bench.isolation.wire import encode_array
from pidm_bench_test_plugins.broken import _held, _key

_LENGTH = struct.Struct(">Q")  # the wire's frame prefix, written here by hand on purpose
_CHUNK = 1 << 20


def _wire_fd() -> int:
    """The file descriptor the worker answers on (its Channel, found among live objects)."""
    return next(o.write_fd for o in gc.get_objects() if type(o).__name__ == "Channel")


def _write(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _header(names: list[str], **extra: object) -> bytes:
    return json.dumps({"ok": True, "diagnostics": None, **extra, "arrays": names}).encode()


class ForgesReply(Method):
    name = "forges-reply"
    profiles = {
        p: {"batch_size": 1, "how": "deep", "on": None, "mb": 1500, "frames": 40}
        for p in ("smoke", "cpu", "paper")
    }

    def reconstruct(self, batch: ObservationBatch) -> Reconstruction:
        if self.config["on"] is None or float(_key(batch)[0]) == self.config["on"]:
            self._forge(_wire_fd())
        return Reconstruction(states=_held(batch))

    def _forge(self, fd: int) -> None:
        how, size = self.config["how"], int(self.config["mb"] * _CHUNK)
        if how == "deep":
            head = b'{"ok": true, "arrays": [], "x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
            _write(fd, _LENGTH.pack(len(head)) + head)
        elif how == "huge":
            head = _header(["states"])
            _write(fd, _LENGTH.pack(len(head)) + head + _LENGTH.pack(size))
            zeros = bytes(_CHUNK)
            for start in range(0, size, _CHUNK):  # the reader stops long before the end
                _write(fd, zeros[: min(_CHUNK, size - start)])
        elif how == "many":
            names = [f"a{i}" for i in range(int(self.config["frames"]))]
            head = _header(names)
            frame = encode_array(np.zeros(size // 8))
            _write(fd, _LENGTH.pack(len(head)) + head)
            for _ in names:
                _write(fd, _LENGTH.pack(len(frame)) + frame)
        elif how == "lying":
            head = _header(["states"])
            # the same header length: the claim takes the place of some of its padding
            frame = encode_array(np.zeros(2)).replace(b"(2,), }" + b" " * 12, b"(1000000000000,), }", 1)
            _write(fd, _LENGTH.pack(len(head)) + head + _LENGTH.pack(len(frame)) + frame)
        else:
            raise ValueError(f"how={how!r}: deep, huge, many or lying")

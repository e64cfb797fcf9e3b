"""The wire between the harness and a method's worker process: length-prefixed frames on
two pipes, a JSON header followed by the message's arrays in ``.npy`` form.

Nothing on the wire is pickled: the harness reads what an untrusted method sends back, and
unpickling it could run the method's code inside the process that holds the truth. Arrays
are read with ``allow_pickle=False``, so an object array cannot cross either.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import select
import struct
import time
from typing import Any

import numpy as np

from pidm_bench.core.arrays import json_default

_LENGTH = struct.Struct(">Q")
# a frame larger than this is a broken or hostile sender, not an answer to read
MAX_FRAME_BYTES = 16 << 30


class ChannelClosed(EOFError):
    """The other end closed its pipe (it exited or was killed)."""


class ChannelTimeout(TimeoutError):
    """No complete message before the deadline."""


class ProtocolError(ValueError):
    """A message that does not follow the wire format."""


def encode_array(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.asanyarray(array), allow_pickle=False)
    return buffer.getvalue()


def decode_array(data: bytes) -> np.ndarray:
    return np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)


class Channel:
    """One end of the wire: ``send`` a header and arrays, ``recv`` them (with a deadline on
    the harness side, so a worker that stops mid-message cannot hang the run)."""

    def __init__(self, read_fd: int, write_fd: int) -> None:
        self.read_fd, self.write_fd = read_fd, write_fd

    def send(self, header: dict[str, Any], arrays: dict[str, np.ndarray] | None = None) -> None:
        arrays = arrays or {}
        head = json.dumps({**header, "arrays": list(arrays)}, default=json_default, allow_nan=True)
        frames = [head.encode(), *(encode_array(a) for a in arrays.values())]
        payload = b"".join(_LENGTH.pack(len(f)) + f for f in frames)
        view = memoryview(payload)
        try:
            while view:
                written = os.write(self.write_fd, view)
                view = view[written:]
        except BrokenPipeError:
            raise ChannelClosed("the other end closed the pipe") from None

    def recv(self, timeout_s: float | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        header_bytes = self._frame(deadline)
        try:
            header = json.loads(header_bytes)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ProtocolError(f"a message header is not JSON ({exc})") from None
        if not isinstance(header, dict) or not isinstance(header.get("arrays", []), list):
            raise ProtocolError("a message header is not a JSON object with an 'arrays' list")
        arrays = {}
        for name in header.pop("arrays", []):
            try:
                arrays[str(name)] = decode_array(self._frame(deadline))
            except ValueError as exc:  # an object array, or bytes that are not .npy
                raise ProtocolError(f"array {name!r} is not a plain numeric .npy array ({exc})") from None
        return header, arrays

    def _frame(self, deadline: float | None) -> bytes:
        (length,) = _LENGTH.unpack(self._exactly(_LENGTH.size, deadline))
        if length > MAX_FRAME_BYTES:
            raise ProtocolError(f"a frame of {length} bytes is larger than the {MAX_FRAME_BYTES} allowed")
        return self._exactly(length, deadline)

    def _exactly(self, n: int, deadline: float | None) -> bytes:
        chunks, got = [], 0
        while got < n:
            if deadline is not None:
                left = deadline - time.monotonic()
                ready, _, _ = select.select([self.read_fd], [], [], max(0.0, left))
                if not ready:
                    raise ChannelTimeout("no complete answer before the deadline")
            chunk = os.read(self.read_fd, min(n - got, 1 << 20))
            if not chunk:
                raise ChannelClosed("the other end closed the pipe")
            chunks.append(chunk)
            got += len(chunk)
        return b"".join(chunks)

    def close(self) -> None:
        for fd in {self.read_fd, self.write_fd}:
            with contextlib.suppress(OSError):
                os.close(fd)

"""The wire between the harness and a method's worker process: length-prefixed frames on
two pipes, a JSON header followed by the message's arrays in ``.npy`` form.

Nothing on the wire is pickled: the harness reads what an untrusted method sends back, and
unpickling it could run the method's code inside the process that holds the truth. Arrays
are read with ``allow_pickle=False``, so an object array cannot cross either.

A method can write to its worker's pipe itself, so the reader believes nothing it is sent:
a message is bounded in total size (all its frames together), in the size and nesting of
its header and in its number of arrays, each bound checked before the bytes are read, and
every way a message can fail to decode is a ``ProtocolError`` with the cause on one line.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import select
import struct
import time
from typing import Any

import numpy as np

from pidm_bench.core.arrays import json_default

_LENGTH = struct.Struct(">Q")
# One message, all its frames together. The largest honest one is a probabilistic method's
# reply: csdi's paper profile on Lorenz-96 sends samples (16, 100, 1000, 20) in float64,
# 256 MiB; four times that is a broken or hostile sender, not an answer to read.
MAX_MESSAGE_BYTES = 1 << 30
# A header is requests, fit facts and per-trial diagnostics: kilobytes, and a few levels deep.
# Parsed JSON takes many times its text in memory, so its text is bounded apart.
MAX_HEADER_BYTES = 16 << 20
MAX_HEADER_DEPTH = 32
# a batch names its few observation arrays, a reply at most states, params and samples
MAX_ARRAYS = 64
# numpy's own bound on a .npy header (``max_header_size``), which honest arrays never near
_NPY_HEADER_BYTES = 10000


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


def decode_array(data: bytes | bytearray) -> np.ndarray:
    """The array of one ``.npy`` frame, a view of ``data`` (no copy: ``np.load`` would copy
    it, and allocate whatever shape the header claims before finding the bytes missing).
    A header whose shape and dtype do not account for exactly the bytes after it, a
    pickled (object) array and a ``.npy`` version this writer never uses are refused."""
    head = io.BytesIO(memoryview(data)[: 16 + _NPY_HEADER_BYTES])
    version = np.lib.format.read_magic(head)
    readers = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
    if version not in readers:
        raise ValueError(f".npy version {version} is not one this wire writes")
    shape, fortran_order, dtype = readers[version](head, max_header_size=_NPY_HEADER_BYTES)
    if dtype.hasobject:
        raise ValueError("an object array would need unpickling")
    count, offset = math.prod(shape), head.tell()
    if count * dtype.itemsize != len(data) - offset:
        held = len(data) - offset
        raise ValueError(f"the header claims shape {shape} of {dtype}, the frame holds {held} bytes")
    array = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
    return array.reshape(shape[::-1]).T if fortran_order else array.reshape(shape)


def _depth(value: Any) -> int:
    """How deeply lists and objects nest in a parsed header (iterative: no recursion)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, level = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is not None:
            deepest = max(deepest, level)
            stack.extend((child, level + 1) for child in children)
    return deepest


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
        """The next message; a ProtocolError (one line) for one that breaks the format or a
        bound, read no further than the frame that breaks it."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        length = self._length(deadline)
        if length > MAX_HEADER_BYTES:
            raise ProtocolError(f"a message header of {length} bytes; at most {MAX_HEADER_BYTES} allowed")
        header = self._header(self._exactly(length, deadline))
        left = MAX_MESSAGE_BYTES - length
        arrays = {}
        for name in header.pop("arrays", []):
            length = self._length(deadline)
            if length > left:
                raise ProtocolError(
                    f"array {name!r} ({length} bytes) takes the message past {MAX_MESSAGE_BYTES} bytes, "
                    "the most one message may hold (a smaller --batch-size sends less per reply)"
                )
            left -= length
            frame = self._exactly(length, deadline)
            try:
                arrays[name] = decode_array(frame)
            except Exception as exc:  # any way untrusted bytes fail to be an array is the sender's
                cause = f"{type(exc).__name__}: {exc}".replace("\n", " ")
                raise ProtocolError(f"array {name!r} is not a plain numeric .npy array ({cause})") from None
        return header, arrays

    @staticmethod
    def _header(data: bytearray) -> dict[str, Any]:
        try:
            header = json.loads(data)
        except RecursionError:  # what the parser raises long before a 100000-deep header ends
            raise ProtocolError(f"a message header nests deeper than {MAX_HEADER_DEPTH} levels") from None
        except MemoryError:
            raise ProtocolError(f"a message header of {len(data)} bytes does not fit in memory") from None
        except ValueError as exc:  # not JSON, not UTF-8
            raise ProtocolError(f"a message header is not JSON ({exc})") from None
        if _depth(header) > MAX_HEADER_DEPTH:
            raise ProtocolError(f"a message header nests deeper than {MAX_HEADER_DEPTH} levels")
        names = header.get("arrays", []) if isinstance(header, dict) else None
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise ProtocolError("a message header is not a JSON object with an 'arrays' list of names")
        if len(names) > MAX_ARRAYS or len(set(names)) < len(names):
            raise ProtocolError(f"a message names {len(names)} arrays; at most {MAX_ARRAYS}, each once")
        return header

    def _length(self, deadline: float | None) -> int:
        """The length of the next frame (read before any of the frame, so it can be refused)."""
        return _LENGTH.unpack(self._exactly(_LENGTH.size, deadline))[0]

    def _exactly(self, n: int, deadline: float | None) -> bytearray:
        """``n`` bytes, read into one buffer (chunks joined at the end would take twice ``n``)."""
        buffer, got = bytearray(n), 0
        view = memoryview(buffer)
        while got < n:
            if deadline is not None:
                left = deadline - time.monotonic()
                ready, _, _ = select.select([self.read_fd], [], [], max(0.0, left))
                if not ready:
                    raise ChannelTimeout("no complete answer before the deadline")
            read = os.readv(self.read_fd, [view[got : got + (1 << 20)]])
            if not read:
                raise ChannelClosed("the other end closed the pipe")
            got += read
        return buffer

    def close(self) -> None:
        for fd in {self.read_fd, self.write_fd}:
            with contextlib.suppress(OSError):
                os.close(fd)

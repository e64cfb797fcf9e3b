"""Fault injection on the wire: replies a method forges on its worker's pipe (a header
nested 100000 deep, an array of 1500 MB, many frames, a ``.npy`` header that lies) are
failed trials with a one-line cause, the run goes on, and the harness reads no more of a
message than the wire's caps allow."""

from __future__ import annotations

import os
import struct
import threading
import tracemalloc

import numpy as np
import pytest

from pidm_bench.core.kinds import PROCESS, SANDBOX
from pidm_bench.data.api import load_test_set
from pidm_bench.execution.runner import run_all
from pidm_bench.execution.spec import RunSpec
from pidm_bench.isolation import sandbox, wire
from pidm_bench.isolation.wire import Channel, ProtocolError, encode_array
from pidm_bench.store.results import load_records

_LENGTH = struct.Struct(">Q")
MB = 1 << 20


def _frame(data: bytes) -> bytes:
    return _LENGTH.pack(len(data)) + data


def _received(*parts: bytes, timeout_s: float = 30) -> tuple[dict, dict]:
    """What the harness's end makes of ``parts`` written to its pipe by a sender that goes
    on writing until the reader stops (a thread, so a pipe's 64 KiB never blocks the test)."""
    read_fd, write_fd = os.pipe()

    def send() -> None:
        try:
            for part in parts:
                view = memoryview(part)
                while view:
                    view = view[os.write(write_fd, view) :]
        except BrokenPipeError:  # the reader gave up on the message: as it should
            pass
        finally:
            os.close(write_fd)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    try:
        return Channel(read_fd, -1).recv(timeout_s)  # the harness's reading end only
    finally:
        os.close(read_fd)
        sender.join()


def _head(names: list[str]) -> bytes:
    return _frame(f'{{"ok": true, "arrays": {names!r}}}'.replace("'", '"').encode())


def test_an_honest_message_crosses_unchanged():
    arrays = {
        "states": np.arange(24.0).reshape(2, 4, 3),
        "f": np.asfortranarray(np.ones((3, 2))),
        "e": np.zeros(0),
    }
    parts = [_head(list(arrays)), *(_frame(encode_array(a)) for a in arrays.values())]
    header, out = _received(*parts)
    assert header == {"ok": True}
    for name, array in arrays.items():
        assert out[name].dtype == array.dtype and np.array_equal(out[name], array)


@pytest.mark.parametrize(
    ("parts", "cause"),
    [
        ([_frame(b'{"arrays": [], "x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}")], "nests deeper than"),
        ([_frame(b'{"arrays": [], "x": ' + b"[" * 40 + b"]" * 40 + b"}")], "nests deeper than"),
        ([_frame(b"[1, 2]")], "not a JSON object"),
        ([_frame(b'{"arrays": [{"a": 1}]}')], "'arrays' list of names"),
        ([_frame(b'{"arrays": "states"}')], "'arrays' list of names"),
        ([_frame(b"\xff\xfe")], "not JSON"),
        ([_head([f"a{i}" for i in range(1000)])], "at most 64"),
        ([_head(["a", "a"])], "each once"),
        ([_head(["states"]), _frame(b"not npy")], "not a plain numeric .npy array"),
        ([_head(["states"]), _frame(encode_array(np.zeros(3))[:-1])], "the frame holds 23 bytes"),
        (
            [_head(["states"]), _frame(encode_array(np.zeros(2)).replace(b"'<f8'", b"'|O' "))],
            "not a plain numeric .npy array",
        ),
        (
            [
                _head(["states"]),
                _frame(encode_array(np.zeros(2)).replace(b"(2,), }" + b" " * 12, b"(1000000000000,), }", 1)),
            ],
            "claims shape (1000000000000,)",
        ),
    ],
    ids=[
        "deep-100000",
        "deep-40",
        "not-object",
        "name-type",
        "names-type",
        "not-utf8",
        "many-names",
        "twice",
        "not-npy",
        "short-npy",
        "object-npy",
        "lying-npy",
    ],
)
def test_every_malformed_message_is_a_one_line_protocol_error(parts, cause):
    with pytest.raises(ProtocolError) as caught:
        _received(*parts)
    assert cause in str(caught.value) and "\n" not in str(caught.value)


def test_a_frame_larger_than_the_message_cap_is_refused_before_a_byte_of_it_is_read():
    # only the length is sent: a reader that waited for the 1500 MB would time out instead
    with pytest.raises(ProtocolError, match="past 1073741824 bytes"):
        _received(_head(["states"]), _LENGTH.pack(1500 * MB))


def test_a_header_larger_than_its_cap_is_refused_before_it_is_read():
    with pytest.raises(ProtocolError, match="at most 16777216 allowed"):
        _received(_LENGTH.pack(100 * MB))


def test_many_frames_each_under_the_cap_are_refused_at_the_cap_of_the_whole_message(monkeypatch):
    """The harness holds no more than the message cap, however the message is cut up."""
    monkeypatch.setattr(wire, "MAX_MESSAGE_BYTES", 4 * MB)
    frame = _frame(encode_array(np.zeros(MB // 8)))  # 1 MiB each, 40 of them
    names = [f"a{i}" for i in range(40)]
    tracemalloc.start()
    try:
        with pytest.raises(ProtocolError, match=r"array 'a3' \(\d+ bytes\) takes the message past 4194304"):
            _received(_head(names), *[frame] * len(names))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 5 * MB  # the cap and the frames' own prefixes, nothing of the other 37 frames


# End to end: a plugin forging its worker's replies in a run


def _key(trial: int) -> float:
    """What the test plugins pick a trial by: its largest first-channel observation."""
    return float(np.nanmax(load_test_set("lorenz63", "id").y[trial, :, 0]))


def _spec(results_dir, method: str, isolation: str = PROCESS, **overrides) -> RunSpec:
    return RunSpec(
        isolation=isolation,
        method=method,
        systems=["lorenz63"],
        splits=["id"],
        trials=3,
        profile="smoke",
        results_dir=results_dir,
        progress=False,
        retries=0,
        overrides=overrides,
    )


@pytest.mark.parametrize(
    ("how", "settings", "cause"),
    [
        ("deep", {}, "a message header nests deeper than 32 levels"),
        ("huge", {"mb": 1500}, "array 'states' (1572864000 bytes) takes the message past 1073741824 bytes"),
        ("many", {"mb": 1, "frames": 40}, "takes the message past 4194304 bytes"),
        ("lying", {}, "claims shape (1000000000000,) of float64, the frame holds 16 bytes"),
    ],
)
def test_a_forged_reply_fails_its_trial_with_the_cause_and_the_run_goes_on(
    results_dir, plugins, monkeypatch, how, settings, cause
):
    monkeypatch.setattr(wire, "MAX_MESSAGE_BYTES", 4 * MB if how == "many" else wire.MAX_MESSAGE_BYTES)
    forger = _spec(results_dir, "forges-reply", how=how, on=_key(1), **settings)
    tracemalloc.start()
    try:
        counts = run_all([forger, _spec(results_dir, "linear-interp")], workers=1)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    records = {(r["method"], r["trial"]): r for r in load_records(results_dir)}
    assert len(records) == 6
    assert [records["forges-reply", t]["status"] for t in range(3)] == ["ok", "failed", "ok"]
    error = records["forges-reply", 1]["error"]
    assert "sent a malformed answer to reconstruct" in error and cause in error and "\n" not in error
    assert all(records["linear-interp", t]["status"] == "ok" for t in range(3))
    assert counts["forges-reply"]["lorenz63"]["failed"] == 1
    assert peak < 64 * MB  # the whole run, next to a 1500 MB or 40 MB reply refused at the cap


@pytest.mark.skipif(not sandbox.probe()[0], reason="bubblewrap does not run here")
def test_in_the_sandbox_a_forged_reply_fails_its_trial_too(results_dir, plugins):
    forger = _spec(results_dir, "forges-reply", isolation=SANDBOX, how="deep", on=_key(1))
    run_all([forger], workers=1)
    records = {r["trial"]: r for r in load_records(results_dir)}
    assert [records[t]["status"] for t in range(3)] == ["ok", "failed", "ok"]
    assert "a message header nests deeper than 32 levels" in records[1]["error"]

"""What running a method apart from the truth costs (``pidm_bench.isolation``):

* ``worker_start``: spawning a method's worker process (and, where bubblewrap works, the
  sandboxed one) up to its answer to ``load``: the price of every (re)start;
* ``wire_round_trip``: one trial's observation batch through the pickle-free wire and back
  (encode, two pipes, decode; an echo thread on the other end);
* ``worker_call`` beside ``in_process_call``: one trial reconstructed by ``linear-interp``
  in a started worker and in this process: the difference is the per-call overhead of
  isolation at one trial per call (its worst case).
"""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from pidm_bench.isolation import sandbox
from pidm_bench.isolation.host import InProcessHost, WorkerHost
from pidm_bench.isolation.session import LoadRequest, batch_message
from pidm_bench.isolation.wire import Channel, encode_array

SYSTEM = "lorenz63"
REQUEST = LoadRequest(method="linear-interp", profile="smoke", system=SYSTEM, progress=False)


def _isolations() -> list:
    works, why = sandbox.probe()
    return [
        "process",
        pytest.param("sandbox", marks=pytest.mark.skipif(not works, reason=f"no sandbox here: {why}")),
    ]


@pytest.mark.benchmark(group="isolation")
@pytest.mark.parametrize("isolation", _isolations())
def test_worker_start(pedantic, isolation: str) -> None:
    hosts: list[WorkerHost] = []

    def fresh():  # untimed: the last round's worker stopped, a new host made
        while hosts:
            hosts.pop().close()
        hosts.append(WorkerHost(REQUEST, isolation))
        return (hosts[-1],), {}

    try:
        description = pedantic(lambda host: host.start(), rounds=5, setup=fresh, warmup_rounds=1)
    finally:
        while hosts:
            hosts.pop().close()
    assert description.name == "linear-interp"


@pytest.fixture(scope="module")
def one_trial(problem):
    return problem(SYSTEM).batch(1)


@pytest.mark.benchmark(group="isolation")
def test_wire_round_trip(benchmark, one_trial) -> None:
    header, arrays = batch_message(one_trial)
    to_echo, from_echo = os.pipe(), os.pipe()
    ours = Channel(from_echo[0], to_echo[1])
    theirs = Channel(to_echo[0], from_echo[1])

    def echo() -> None:
        while True:
            h, a = theirs.recv()
            if h.get("op") == "exit":
                return
            theirs.send(h, a)

    thread = threading.Thread(target=echo, daemon=True)
    thread.start()

    def round_trip():
        ours.send(header, arrays)
        return ours.recv(timeout_s=30)

    try:
        back_header, back = benchmark(round_trip)
    finally:
        ours.send({"op": "exit"})
        thread.join(10)
        ours.close()
        theirs.close()
    assert np.array_equal(back["mask"], arrays["mask"])
    benchmark.extra_info["array_bytes"] = sum(len(encode_array(a)) for a in arrays.values())


@pytest.fixture(scope="module")
def worker():
    with WorkerHost(REQUEST) as host:
        host.fit(progress=False)
        yield host


@pytest.mark.benchmark(group="isolation")
def test_worker_call(benchmark, worker, one_trial) -> None:
    out = benchmark(worker.reconstruct, one_trial)
    assert out.states.shape == one_trial.y.shape


@pytest.mark.benchmark(group="isolation")
def test_in_process_call(benchmark, one_trial) -> None:
    with InProcessHost(REQUEST) as host:
        host.fit(progress=False)
        out = benchmark(host.reconstruct, one_trial)
    assert out.states.shape == one_trial.y.shape

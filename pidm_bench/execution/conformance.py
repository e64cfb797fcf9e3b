"""``pidm-bench check-plugin NAME``: tells a plugin author exactly what is wrong.

Runs the method the way a real run does, in a worker process of its own (under the sandbox
where bubblewrap works), on two frozen trials of one system, every call under a timeout,
and checks the interface: it loads, declares its profiles, fits, returns states (and
parameters or samples where it declares them) of the right shapes and a real floating
dtype, finite, is deterministic under the trials' seeds, does not depend on which trials
share its batch, saves and reloads to the same output, keeps its declared capabilities
(torch, oracle), and never reaches for held-out data (the test files, derived test sets,
results).
"""

from __future__ import annotations

import numpy as np

from pidm_bench.core.errors import ConfigError
from pidm_bench.core.interface import PROFILES
from pidm_bench.core.kinds import PROCESS, SANDBOX
from pidm_bench.core.registry import get_entry
from pidm_bench.data.api import load_test_set
from pidm_bench.data.batching import make_batch
from pidm_bench.isolation import sandbox
from pidm_bench.isolation.host import MethodFailure, make_host
from pidm_bench.isolation.session import LoadRequest
from pidm_bench.science.scoring import OutputError, check_output
from pidm_bench.systems import get_system

DEFAULT_TIMEOUT_S = 300.0


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-6, atol=1e-8, equal_nan=True))


def check_plugin(
    name: str,
    system_name: str = "lorenz63",
    profile: str = "smoke",
    timeout_s: float | None = DEFAULT_TIMEOUT_S,
    isolation: str | None = None,
) -> tuple[list[str], list[str]]:
    """Returns (problems, passed checks), each a list of one-line messages. ``isolation``
    defaults to the sandbox where bubblewrap works, else a worker process."""
    get_entry(name)
    system = get_system(system_name)
    if isolation is None:
        isolation = SANDBOX if sandbox.probe()[0] else PROCESS
    problems: list[str] = []
    notes: list[str] = [f"runs in isolation '{isolation}', every call limited to {timeout_s:g} s"]
    host = make_host(LoadRequest(name, profile, system_name), isolation)
    try:
        _check(host, name, system, profile, timeout_s, problems, notes)
    finally:
        host.close()
    # as the harness received them from the worker's tripwire, not as the plugin reports them
    hits = getattr(host, "guard_hits", [])
    if hits:
        problems.append(
            f"tried to reach held-out data ({hits[0]}); a method may use only its batch and fit(data)"
        )
    return problems, notes


def _check(host, name, system, profile, timeout_s, problems, notes) -> None:  # noqa: C901 - a checklist
    try:
        description = host.start()
    except (MethodFailure, ConfigError) as exc:
        problems.append(f"does not load: {exc}")
        return
    source = f"{description.distribution} {description.package_version}"
    notes.append(f"loads as {description.class_path} ({source})")
    if description.name != name:
        problems.append(
            f"class attribute name is {description.name!r} but it is registered as {name!r}; make them equal"
        )
    missing = [p for p in PROFILES if p not in description.profiles]
    if missing:
        problems.append(f"profiles lacks {missing}; define a configuration for each of {list(PROFILES)}")
        return
    caps = description.caps
    ts = load_test_set(system.name, "id")

    def call(indices: list[int]):
        return host.reconstruct(make_batch(ts, indices, oracle=caps.oracle), timeout_s)

    try:
        host.fit(False, timeout_s)
        first = call([0, 1])
    except MethodFailure as exc:
        problems.append(f"running it failed: {exc}")
        return
    notes.append(f"fits and reconstructs at the {profile} profile")
    try:
        length = len(ts.times)
        check_output(first.states, first.params, system, 2, length, caps.estimates_parameters, first.samples)
        notes.append("states (and parameters where declared) have the right shapes and a floating dtype")
    except OutputError as exc:
        problems.append(f"{exc}; return Reconstruction(states=(B, L, D) floats, params=(B, P) floats)")
        return
    if not np.all(np.isfinite(first.states)):
        problems.append(
            "states contain NaN or Inf on a smoke problem; the runner will mark such trials diverged"
        )
    if first.params is not None and not caps.estimates_parameters:
        problems.append(
            "returns params but does not declare estimates_parameters=True; declare it to be scored"
        )
    if caps.probabilistic and first.samples is None:
        problems.append("declares probabilistic but returns no samples (B, S, L, D)")
    if first.diagnostics is not None and len(first.diagnostics) != 2:
        problems.append(
            f"diagnostics has {len(first.diagnostics)} entries for 2 trials; give one dict per trial"
        )
    try:
        again = call([0, 1])
        alone = call([1])
    except MethodFailure as exc:
        problems.append(f"a second call failed: {exc}")
        return
    if _same(first.states, again.states) and _same(first.params, again.params):
        notes.append("deterministic under the trials' seeds")
    else:
        problems.append("two runs with the same batch.seeds differ; draw randomness from batch.seeds")
    if _same(alone.states[0], np.asarray(first.states)[1]):
        notes.append("a trial's result does not depend on the other trials in its batch")
    else:
        problems.append(
            "trial 1 alone differs from trial 1 in a batch with trial 0; seed each trial separately"
        )
    if caps.trainable:
        try:
            host.reload(timeout_s)
            reloaded = call([0, 1])
        except MethodFailure as exc:
            problems.append(f"save() and load() failed: {exc}")
            return
        if _same(first.states, reloaded.states):
            notes.append("save/load round trip reproduces the output")
        else:
            problems.append("after save() and load() the output differs; save everything fit() learned")
    if host.facts.get("torch_loaded") and not caps.needs_torch:
        problems.append("imported torch but does not declare needs_torch=True")

"""``pidm-bench check-plugin NAME``: tells a plugin author exactly what is wrong.

Runs the method on two frozen trials of one system at the smoke profile and checks the
interface: it imports, declares its profiles, fits, saves and reloads to the same output,
returns states (and parameters or samples where it declares them) of the right shapes
and finite, is deterministic under the trials' seeds, does not depend on which trials
share its batch, and keeps its declared capabilities (torch, oracle)."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from pidm_bench.batching import make_batch, make_training_data
from pidm_bench.data.api import load_test_set
from pidm_bench.interface import PROFILES, Method
from pidm_bench.registry import PluginError, get_entry
from pidm_bench.scoring import OutputError, check_output
from pidm_bench.systems import get_system


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-6, atol=1e-8, equal_nan=True))


def check_plugin(
    name: str, system_name: str = "lorenz63", profile: str = "smoke"
) -> tuple[list[str], list[str]]:
    """Returns (problems, passed checks), each a list of one-line messages."""
    problems: list[str] = []
    notes: list[str] = []
    torch_before = "torch" in sys.modules
    try:
        cls = get_entry(name).load()
    except PluginError as exc:
        return [str(exc)], notes
    notes.append(f"imports as {cls.__module__}.{cls.__name__}")
    if cls.name != name:
        problems.append(
            f"class attribute name is {cls.name!r} but it is registered as {name!r}; make them equal"
        )
    missing = [p for p in PROFILES if p not in cls.profiles]
    if missing:
        problems.append(f"profiles lacks {missing}; define a configuration for each of {list(PROFILES)}")
        return problems, notes
    system = get_system(system_name)
    caps = cls.capabilities
    try:
        config = cls.default_config(profile, system)
        method: Method = cls(system, config, "cpu")
        if caps.trainable:
            method.fit(make_training_data(system_name, progress=False))
        ts = load_test_set(system_name, "id")
        batch2 = make_batch(ts, [0, 1], oracle=caps.oracle)
        first = method.reconstruct(batch2)
    except Exception as exc:  # the author needs the failure, whatever it is
        problems.append(f"running it raised {type(exc).__name__}: {exc}")
        return problems, notes
    notes.append(f"fits and reconstructs at the {profile} profile")
    try:
        check_output(first.states, first.params, system, 2, len(ts.times), caps.estimates_parameters)
        notes.append("states (and parameters where declared) have the right shapes")
    except OutputError as exc:
        problems.append(f"{exc}; return Reconstruction(states=(B, L, D) array, params=(B, P) array)")
        return problems, notes
    if not np.all(np.isfinite(first.states)):
        problems.append(
            "states contain NaN or Inf on a smoke problem; the runner will mark such trials diverged"
        )
    if first.params is not None and not caps.estimates_parameters:
        problems.append(
            "returns params but does not declare estimates_parameters=True; declare it to be scored"
        )
    if caps.probabilistic:
        s = getattr(first.samples, "shape", None)
        if s is None or len(s) != 4 or (s[0], s[2], s[3]) != (2, len(ts.times), system.state_dim):
            problems.append(f"declares probabilistic but samples have shape {s}, expected (B, S, L, D)")
    if first.diagnostics is not None and len(first.diagnostics) != 2:
        problems.append(
            f"diagnostics has {len(first.diagnostics)} entries for 2 trials; give one dict per trial"
        )
    again = method.reconstruct(make_batch(ts, [0, 1], oracle=caps.oracle))
    if _same(first.states, again.states) and _same(first.params, again.params):
        notes.append("deterministic under the trials' seeds")
    else:
        problems.append("two runs with the same batch.seeds differ; draw randomness from batch.seeds")
    alone = method.reconstruct(make_batch(ts, [1], oracle=caps.oracle))
    if _same(alone.states[0], np.asarray(first.states)[1]):
        notes.append("a trial's result does not depend on the other trials in its batch")
    else:
        problems.append(
            "trial 1 alone differs from trial 1 in a batch with trial 0; seed each trial separately"
        )
    if caps.trainable:
        with tempfile.TemporaryDirectory() as tmp:
            method.save(Path(tmp))
            fresh = cls(system, config, "cpu")
            fresh.load(Path(tmp))
            reloaded = fresh.reconstruct(make_batch(ts, [0, 1], oracle=caps.oracle))
        if _same(first.states, reloaded.states):
            notes.append("save/load round trip reproduces the output")
        else:
            problems.append("after save() and load() the output differs; save everything fit() learned")
    if not torch_before and not caps.needs_torch and "torch" in sys.modules:
        problems.append("imported torch but does not declare needs_torch=True")
    return problems, notes

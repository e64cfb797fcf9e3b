"""The reference-posterior study: every method's samples on a subset of the Lorenz-63 and
Rossler test trials scored by their energy distance to the exact posterior
(``pidm_bench.science.reference_posterior``).

The methods' samples come from a run that saved them (``pidm-bench run --save-samples``),
a point method's reconstruction from ``--save-reconstructions``: a point estimate is a
one-member sample, and the distance says how far it is from the posterior as a whole. The
references are computed here, from the frozen truth and observations (the judge's
side: no method sees them), and cached by trial, proposal count and seed.

Trials: the first ``trials`` of each split on which the forward map stretches errors by at
most ``MAX_STRETCH_DECADES`` powers of ten, exp(lambda_1 t_L) by the trial's own largest
Lyapunov exponent (the frozen regimes table): half of float64's 16 digits, so the
posterior's width in x0 stays resolvable. That keeps every Rossler trial (lambda_1 <= 0.1:
at most 2 decades over t_L = 50) and the Lorenz-63 trials that are not chaotic (a chaotic one,
lambda_1 ~ 1, stretches by 22 decades: its posterior is narrower than float64 resolves; the
science module's docstring). Two references per trial from two seeds: their distance is
the study's floor (how well the reference itself has converged).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import asdict
from functools import cache
from pathlib import Path

import numpy as np

from pidm_bench.data.api import load_test_set
from pidm_bench.data.paths import cache_dir
from pidm_bench.data.regimes import load_regimes
from pidm_bench.data.store import TestSet
from pidm_bench.render.posterior import MethodDistance, ReferenceSummary
from pidm_bench.science.reference_posterior import (
    Observations,
    ReferencePosterior,
    energy_distance,
    forward,
    mean_pairwise_distance,
    posterior_mode,
    reference_posterior,
)
from pidm_bench.store.reconstructions import (
    read_reconstruction,
    read_samples,
    reconstructions_dir,
    samples_dir,
)
from pidm_bench.store.results import results_file

SYSTEMS = ("lorenz63", "rossler")
MAX_STRETCH_DECADES = 8.0
SUBSTEPS = 4
# the effective sample size a reference needs to score methods against (below it the
# trial is listed, not scored: its own floor says how far from converged it is)
MIN_ESS = 100


def observations_of(ts: TestSet, trial: int) -> Observations:
    """What the reference conditions on: trial ``trial``'s observations (NaN elsewhere),
    its noise std in physical units and its split's prior box on the parameters."""
    seen = ts.mask[trial][:, None] & np.isfinite(ts.y[trial])
    return Observations(
        y=np.where(seen, ts.y[trial], np.nan),
        noise_std=ts.noise_std_norm * ts.normalisation.state_scale,
        dt=float(ts.times[1] - ts.times[0]),
        ranges=ts.system.ranges(ts.split),
    )


def stretch_decades(system: str, split: str, trial: int, ts: TestSet) -> float:
    """log10 of exp(lambda_1 t_L): how many powers of ten the trial's flow stretches an error
    in x0 over its whole window (0 where it contracts)."""
    row = load_regimes()[(system, split, trial)]
    span = float(ts.times[-1] - ts.times[0])
    return max(float(row.exponents[0]), 0.0) * span / float(np.log(10.0))


def study_trials(system: str, split: str, trials: int) -> list[int]:
    """The first ``trials`` trials of ``split`` whose flow stretches by at most
    ``MAX_STRETCH_DECADES`` powers of ten."""
    ts = load_test_set(system, split)
    return [i for i in range(trials) if stretch_decades(system, split, i, ts) <= MAX_STRETCH_DECADES]


def _cached_reference(
    ts: TestSet,
    trial: int,
    *,
    proposals: int,
    draws: int,
    seed: int,
    find_mode: Callable[[], tuple[np.ndarray, np.ndarray]],
) -> ReferencePosterior:
    """The reference of one trial for one seed, from the cache where it was drawn before;
    ``find_mode`` gives the mode and Laplace covariance where it must be drawn."""
    key = hashlib.sha256(
        json.dumps([ts.sha256, trial, proposals, draws, seed, SUBSTEPS]).encode()
    ).hexdigest()
    name = ts.system.name
    path = cache_dir() / "reference-posterior" / f"{name}-{ts.split}-{trial:04d}-{key[:16]}.npz"
    if path.is_file():
        data = np.load(path)
        return ReferencePosterior(
            data["states"],
            data["params"],
            data["mode"],
            data["laplace_cov"],
            float(data["ess"]),
            proposals,
            int(data["rounds"]),
        )
    mode, cov = find_mode()
    ref = reference_posterior(
        ts.system,
        observations_of(ts, trial),
        mode=mode,
        cov=cov,
        proposals=proposals,
        draws=draws,
        seed=seed,
        substeps=SUBSTEPS,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    # float32 trajectories: the distances are read to 1e-3 of the state's scale
    np.savez(
        tmp,
        **{k: v for k, v in asdict(ref).items() if k != "proposals"}
        | {"states": ref.states.astype(np.float32)},
    )
    tmp.replace(path)
    return ref


def _method_draws(results_dir: Path, profile: str, method: str, trial: int, ts: TestSet) -> np.ndarray | None:
    """A method's samples (S, L, D) for one trial of ``ts``, or its point reconstruction as
    one member, or None where the run saved neither (or the trial failed)."""
    records = results_file(results_dir, profile, method, ts.system.name, ts.split)
    samples = read_samples(samples_dir(records), trial, ts.system)
    if samples is not None:
        return samples
    point = read_reconstruction(reconstructions_dir(records), trial, ts.system)
    return None if point is None else point[None]


def run_study(
    results_dir: Path,
    *,
    profile: str,
    trials: int,
    proposals: int,
    draws: int,
    systems: tuple[str, ...] = SYSTEMS,
    seed: int = 0,
) -> tuple[list[ReferenceSummary], list[MethodDistance]]:
    """The references of the study's trials and every method's distance to them; a
    method is any folder under ``results_dir/profile`` with saved samples or
    reconstructions for them."""
    methods = sorted(p.name for p in (Path(results_dir) / profile).iterdir() if p.is_dir())
    summaries: list[ReferenceSummary] = []
    distances: list[MethodDistance] = []
    for system in systems:
        for split in ("id", "ood"):
            ts = load_test_set(system, split)
            for trial in study_trials(system, split, trials):
                summary, ref, spread = _summary(ts, trial, proposals, draws, seed)
                summaries.append(summary)
                if not summary.converged:
                    continue
                for method in methods:
                    found = _method_draws(results_dir, profile, method, trial, ts)
                    if found is None:
                        continue
                    finite = np.isfinite(found).all()
                    distance = energy_distance(found, ref.states, b_within=spread) if finite else float("nan")
                    distances.append(MethodDistance(method, system, split, trial, len(found), distance))
    return summaries, distances


def _summary(
    ts: TestSet, trial: int, proposals: int, draws: int, seed: int
) -> tuple[ReferenceSummary, ReferencePosterior, float]:
    """One trial's two references (seeds ``seed`` and ``seed + 1``), what they say of
    themselves, and the first one's mean pairwise distance; the first is the one the
    methods are scored against."""
    truth = np.concatenate([ts.states[trial][0], ts.params[trial]])
    # searched at most once for both seeds, from the truth (the judge's side: the truth lies
    # in the posterior's typical set), and not at all where both are cached
    find_mode = cache(
        lambda: posterior_mode(ts.system, observations_of(ts, trial), start=truth, substeps=SUBSTEPS)
    )
    ref, again = (
        _cached_reference(ts, trial, proposals=proposals, draws=draws, seed=s, find_mode=find_mode)
        for s in (seed, seed + 1)
    )
    spread = mean_pairwise_distance(ref.states)  # once per reference: every distance to it needs it
    system = ts.system.name
    at_truth = forward(
        ts.system,
        ts.states[trial][None, 0],
        ts.params[trial][None],
        steps=ts.states.shape[1],
        dt=float(ts.times[1] - ts.times[0]),
        substeps=SUBSTEPS,
    )[0]
    summary = ReferenceSummary(
        system=system,
        split=ts.split,
        trial=trial,
        regime=load_regimes()[(system, ts.split, trial)].label,
        stretch=stretch_decades(system, ts.split, trial, ts),
        ess=ref.ess,
        proposals=proposals,
        rounds=ref.rounds,
        converged=min(ref.ess, again.ess) >= MIN_ESS,
        floor=energy_distance(again.states, ref.states, b_within=spread),
        spread=float(np.mean(ref.states.std(axis=0, ddof=1))),
        forward_error=float(np.max(np.abs(at_truth - ts.states[trial]))),
        posterior_mean_point=energy_distance(ref.states.mean(axis=0)[None], ref.states, b_within=spread),
    )
    return summary, ref, spread

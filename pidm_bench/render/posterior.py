"""The reference-posterior page (``posterior_reference``.md, .tex, .html and the raw
per-trial distances as .json): every method's energy distance to the exact posterior on
the study's Lorenz-63 and Rossler trials (computed by ``pidm_bench.execution.posterior_study``, which
fills the two row types defined here), beside what the references say of themselves
(effective sample size, the floor between two independent references, the forward map's
error)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.render.formats import Section, fmt, mean_std, write_document
from pidm_bench.systems import get_system


@dataclass(frozen=True)
class ReferenceSummary:
    """What a trial's reference says of itself: effective sample size of its proposals,
    the distance between its two independent draws (the floor), the posterior's mean
    per-entry std, the forward map's largest error at the truth, and the distance of a
    point at the posterior mean (the best a point estimate can do, near
    E|B - B'| / 2). ``converged``: both draws reached the study's least ESS (only those
    trials score the methods); ``rounds`` the proposals the first draw took; ``stretch``
    the powers of ten the trial's flow stretches an error in x0 by over its window."""

    system: str
    split: str
    trial: int
    regime: str
    stretch: float
    ess: float
    proposals: int
    rounds: int
    converged: bool
    floor: float
    spread: float
    forward_error: float
    posterior_mean_point: float


@dataclass(frozen=True)
class MethodDistance:
    """One method's energy distance to one trial's reference; ``members`` 1 for a point."""

    method: str
    system: str
    split: str
    trial: int
    members: int
    distance: float


STEM = "posterior_reference"
POSTERIOR_MEAN = "posterior mean (a point; reference)"
SECOND_DRAW = "second reference draw (the floor)"


def _finite(value: float) -> float | None:
    return value if np.isfinite(value) else None


def _distance_rows(summaries: list[ReferenceSummary], distances: list[MethodDistance]) -> list[list[str]]:
    """One row per method, by mean distance (a missing or non-finite trial ranks it last),
    then the two reference rows."""
    scored = [s for s in summaries if s.converged]
    expected = len(scored)
    frame = pd.DataFrame([asdict(d) for d in distances])
    rows: list[tuple[float, list[str]]] = []
    for method, group in frame.groupby("method") if distances else ():
        finite = group["distance"].dropna()
        lost = expected - len(finite)
        members = sorted(set(group["members"]))
        kind = "point" if members == [1] else f"samples, S = {'/'.join(map(str, members))}"
        by_split = {s: group[group["split"] == s]["distance"].mean() for s in ("id", "ood")}
        mean = float(finite.mean()) if len(finite) else float("nan")
        rows.append(
            (
                np.inf if lost else mean,
                [
                    str(method),
                    kind,
                    f"{len(finite)} / {expected}",
                    mean_std(mean, float(finite.std(ddof=1)) if len(finite) > 1 else float("nan"), 3),
                    fmt(float(finite.median()) if len(finite) else float("nan"), 3),
                    fmt(float(by_split["id"]), 3),
                    fmt(float(by_split["ood"]), 3),
                ],
            )
        )
    table = [row for _, row in sorted(rows, key=lambda r: r[0])]
    for label, values in (
        (POSTERIOR_MEAN, [s.posterior_mean_point for s in scored]),
        (SECOND_DRAW, [s.floor for s in scored]),
    ):
        v = np.asarray(values)
        split = np.asarray([s.split for s in scored])
        table.append(
            [
                label,
                "point" if label == POSTERIOR_MEAN else "samples",
                f"{len(v)} / {expected}",
                mean_std(float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else float("nan"), 3),
                fmt(float(np.median(v)), 3),
                fmt(float(v[split == "id"].mean()) if (split == "id").any() else float("nan"), 3),
                fmt(float(v[split == "ood"].mean()) if (split == "ood").any() else float("nan"), 3),
            ]
        )
    return table


def write_posterior_page(
    out_dir: Path,
    summaries: list[ReferenceSummary],
    distances: list[MethodDistance],
    *,
    min_ess: int,
    max_stretch: float,
    command: str,
) -> list[Path]:
    """The page and its raw distances; ``min_ess`` the ESS a reference needed to score the
    methods, ``max_stretch`` the trials' stretch bound, ``command`` what made them (all
    shown on the page)."""
    references = [
        [
            get_system(s.system).title,
            s.split,
            str(s.trial),
            s.regime,
            f"{s.stretch:.1f}",
            f"{s.ess:.0f} of {s.proposals} ({100 * s.ess / s.proposals:.0f}%)"
            + (f", round {s.rounds}" if s.rounds > 1 else ""),
            "yes" if s.converged else "no: not scored",
            fmt(s.floor, 4),
            fmt(s.spread, 3),
            f"{s.forward_error:.1e}",
            fmt(s.posterior_mean_point, 3),
        ]
        for s in summaries
    ]
    systems = list(dict.fromkeys(s.system for s in summaries))
    sections = [
        Section(
            key=f"distances-{system}",
            title=f"Energy distance to the reference posterior: {get_system(system).title}",
            headers=["method", "scored by", "trials", "mean ± std", "median", "ID mean", "OOD mean"],
            rows=_distance_rows(
                [s for s in summaries if s.system == system], [d for d in distances if d.system == system]
            ),
            intro=(
                "Each method's samples (or its point estimate, as one member) on each study trial against "
                "the exact posterior's draws: energy distance 2 E|A - B| - E|A - A'| - E|B - B'|, |.| the "
                "root mean square over the trajectory's 1000 x D entries (state units, like the RMSE). "
                "0 is the posterior itself; lower is closer."
            ),
            notes=[
                f"{POSTERIOR_MEAN}: the posterior's own mean as a point estimate, the best a point can "
                "score (about half the posterior's mean pairwise distance).",
                f"{SECOND_DRAW}: a reference drawn with another seed against the first: how far the "
                "references themselves are from converged (the resolution of this table).",
                "A method short of the trial count lost trials (failed or non-finite) and is ranked last.",
            ],
        )
        for system in systems
    ]
    sections.append(
        Section(
            key="references",
            title="The references",
            headers=[
                "system",
                "split",
                "trial",
                "regime",
                "stretch (decades)",
                "ESS",
                "scored",
                "floor",
                "posterior std",
                "forward error",
                "posterior mean as a point",
            ],
            rows=references,
            intro=(
                "The exact strong-constraint posterior over the initial state and the parameters (flat "
                "prior on x0, uniform on the split's parameter box), by importance sampling from a "
                "Student-t at its Laplace approximation (pidm_bench.science.reference_posterior). Only "
                f"trials whose flow stretches an error in x0 by at most {max_stretch:g} powers of ten "
                "over the window (exp(lambda_1 t_L), the trial's own largest exponent): every Rossler "
                "trial, and the Lorenz-63 trials that are not chaotic; over 50 time units a chaotic "
                "Lorenz-63 orbit stretches by about 22, and the posterior of x0 is narrower than float64 "
                "resolves."
            ),
            notes=[
                f"ESS: the proposals' effective sample size (Kish), after the rounds that moved a poor "
                f"proposal to its weighted draws; a trial scores the methods only where both references "
                f"reach {min_ess}; floor: energy distance between two "
                "references from different seeds; posterior std: mean over entries of the draws' std; "
                "forward error: the reference's RK4 forward map at the true (x0, theta) against the "
                "frozen truth, largest absolute difference.",
                f"Made by: {command}",
            ],
        )
    )
    paths = write_document(out_dir, STEM, "Distance to the reference posterior", sections)
    raw = out_dir / f"{STEM}.json"
    raw.write_text(
        json.dumps(
            {
                "references": [asdict(s) for s in summaries],
                # a lost trial's distance is null (NaN is not JSON)
                "distances": [{**asdict(d), "distance": _finite(d.distance)} for d in distances],
            },
            indent=1,
        )
        + "\n",
        encoding="utf-8",
    )
    return [*paths, raw]

"""The CRPS view of the leaderboard, beside the RMSE one: per-condition probabilistic scores
(CRPS, spread-skill, coverage of the central 50% and 90% intervals), methods by mean rank
of CRPS, and the rank histograms per system, from the records' ``crps*`` metrics
(``pidm_bench.science.probabilistic``).

A method without samples is scored by its point estimate, CRPS = MAE, and marked so (its
coverage and spread are undefined). A failed or non-finite trial scores 999, as in the RMSE
view. Records written before these scores existed have none: the page says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.core.kinds import FAILED
from pidm_bench.render.formats import MISSING, fmt, mean_std, write_table
from pidm_bench.render.leaderboard import CONDITIONS, ORACLE_MARK
from pidm_bench.science.metrics import PAPER_NAN_SCORE, paper_score
from pidm_bench.science.probabilistic import CENTRAL_INTERVALS, ENSEMBLE, POINT, coverage_key, nominal_from
from pidm_bench.science.statistics import summarise
from pidm_bench.store.results import Records, latest, load_records, records_frame
from pidm_bench.systems import SYSTEM_NAMES

# the probabilistic sweep's records (K posterior samples of the PIDM-DP family, 10 trials per
# condition; leaderboard/reproduce.sh), a results folder beside the leaderboard's
SWEEP_FOLDER = "probabilistic"
SWEEP_NOTE = (
    "The probabilistic sweep: pidm-dp, pure-ai and ddpm-prior drawing K = 8 posterior samples per "
    "trial (posterior_samples = 8; their leaderboard records draw one), the first 10 trials of each "
    "condition; records apart from the leaderboard's (results/probabilistic), at 8 times the sampling "
    "cost (see the cost column of leaderboard_cost)."
)


def sweep_records(results_dir: Path, profile: str) -> Records:
    """The probabilistic sweep's records of the paper's suite (empty where none was run)."""
    folder = Path(results_dir) / SWEEP_FOLDER
    if not folder.is_dir():
        return Records([], [], 0, 0)
    return load_records(folder, profile).of_systems(SYSTEM_NAMES)


def sweep_frame(results_dir: Path, profile: str) -> pd.DataFrame:
    """The probabilistic sweep's latest record per trial, as the verdict reads it."""
    return latest(records_frame(sweep_records(results_dir, profile)))


NO_SCORES = (
    "No probabilistic scores in these records (they predate them): run the methods again to score CRPS."
)
POINT_LABEL = "point: CRPS = MAE"
NOTES = [
    "CRPS: the fair ensemble estimator (Ferro 2014), per entry in physical units, averaged over "
    "all steps and channels like the RMSE; a failed or non-finite trial scores 999.",
    f"{POINT_LABEL}: a method without samples, scored by its point estimate (the CRPS of a point "
    "mass is the absolute error); it has no spread, coverage or rank histogram.",
    "Spread-skill: sqrt((S+1)/S) x RMS ensemble std / RMSE of the ensemble mean, pooled over "
    "the trials (1: calibrated; below 1: over-confident).",
    "Coverage: share of entries whose truth lies in the members' central 50% / 90% interval "
    "(nominal from S >= 3 / S >= 19 members; fewer members cover less).",
]


def crps_scores(frame: pd.DataFrame) -> np.ndarray:
    """Each row's CRPS by the paper's non-finite rule, a failed trial's 999: a failure
    counts against its method, as in the RMSE view."""
    return np.array(
        [
            PAPER_NAN_SCORE if failed else paper_score(float(c))
            for failed, c in zip(frame["status"] == FAILED, frame["m.crps"], strict=True)
        ]
    )


def probabilistic_stats(records: list[dict]) -> pd.DataFrame:
    """One row per method, system and split that has probabilistic scores: the CRPS
    summary (failed and non-finite trials at 999), its rank in the condition, the kind
    (ensemble, point or mixed), the members, pooled spread-skill and mean coverages. Empty
    where no record has them."""
    frame = latest(records_frame(records))
    if frame.empty or "m.crps_kind" not in frame:
        return pd.DataFrame()
    frame = frame[frame["m.crps_kind"].notna() | (frame["status"] == FAILED)]
    rows = []
    for (method, system, split), g in frame.groupby(["method", "system", "split"], sort=False):
        kinds = set(g["m.crps_kind"].dropna())
        if not kinds:
            continue
        score = crps_scores(g)
        ensemble = g[g["m.crps_kind"] == ENSEMBLE]
        rows.append(
            {
                "method": method,
                "system": system,
                "split": split,
                "n": len(g),
                "oracle": bool(g["oracle"].fillna(False).any()),
                "kind": kinds.pop() if len(kinds) == 1 else "mixed",
                "members": _members(ensemble),
                "crps_mean": float(score.mean()),
                "crps_std": float(score.std(ddof=1)) if len(score) > 1 else float("nan"),
                "spread_skill": _pooled_spread_skill(ensemble),
                **{
                    coverage_key(level): _mean(
                        ensemble[ensemble["m.crps_members"] >= nominal_from(level)],
                        f"m.{coverage_key(level)}",
                    )
                    for level in CENTRAL_INTERVALS
                },
            }
        )
    stats = pd.DataFrame(rows)
    if not stats.empty:
        stats["rank"] = stats.groupby(["system", "split"])["crps_mean"].rank(method="min")
    return stats


def _members(frame: pd.DataFrame) -> str:
    counts = sorted({int(m) for m in frame.get("m.crps_members", pd.Series(dtype=float)).dropna()})
    return "/".join(str(c) for c in counts) if counts else MISSING


def _mean(frame: pd.DataFrame, column: str) -> float:
    values = frame[column].to_numpy(dtype=float) if column in frame else np.array([])
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else float("nan")


def _pooled_spread_skill(frame: pd.DataFrame) -> float:
    """The spread-skill ratio over the trials: RMS spread over RMS error of the ensemble
    mean, pooled before dividing (a per-trial ratio is noisy), with the (S+1)/S factor."""
    if frame.empty:
        return float("nan")
    spread = frame["m.ensemble_spread"].to_numpy(dtype=float)
    skill = frame["m.ensemble_mean_rmse"].to_numpy(dtype=float)
    members = frame["m.crps_members"].to_numpy(dtype=float)
    keep = np.isfinite(spread) & np.isfinite(skill)
    if not keep.any():
        return float("nan")
    factor = np.sqrt((members[keep] + 1) / members[keep])
    return float(np.sqrt(np.mean((factor * spread[keep]) ** 2)) / np.sqrt(np.mean(skill[keep] ** 2)))


def _label(method: str, oracle: bool, kind: str) -> str:
    return method + (ORACLE_MARK if oracle else "") + (f" ({POINT_LABEL})" if kind == POINT else "")


def crps_summary_rows(stats: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """Methods by mean rank of CRPS; one column per condition (mean ± std CRPS)."""
    present = [c for c in CONDITIONS if ((stats.system == c[0]) & (stats.split == c[1])).any()]
    headers = ["method", "mean CRPS rank", "scored by", *[f"{s} {split}" for s, split in present]]
    rows = []
    for method, g in stats.groupby("method"):
        kinds = set(g["kind"])
        cells = {(r.system, r.split): mean_std(r.crps_mean, r.crps_std, 3) for r in g.itertuples()}
        kind = kinds.pop() if len(kinds) == 1 else "mixed"
        scored_by = POINT_LABEL if kind == POINT else (f"{kind}, S = {'/'.join(sorted(set(g['members'])))}")
        rows.append(
            (
                float(g["rank"].mean()),
                [
                    _label(method, bool(g.oracle.any()), ""),
                    fmt(float(g["rank"].mean()), 2),
                    scored_by,
                    *[cells.get(c, MISSING) for c in present],
                ],
            )
        )
    return headers, [r for _, r in sorted(rows, key=lambda x: x[0])]


def crps_condition_rows(stats: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """Every condition's methods by CRPS, with spread-skill and coverage where they have samples."""
    headers = [
        "system",
        "split",
        "method",
        "CRPS mean ± std",
        "rank",
        "S",
        "spread-skill",
        "cover 50%",
        "cover 90%",
        "n",
    ]
    order = {c: i for i, c in enumerate(CONDITIONS)}
    stats = stats.assign(_o=[order.get((s, sp), 99) for s, sp in zip(stats.system, stats.split, strict=True)])
    rows = [
        [
            r.system,
            r.split,
            _label(r.method, r.oracle, r.kind),
            mean_std(r.crps_mean, r.crps_std),
            fmt(r.rank, 0),
            r.members,
            fmt(r.spread_skill, 2),
            fmt(r.coverage_50, 2),
            fmt(r.coverage_90, 2),
            str(r.n),
        ]
        for r in stats.sort_values(["_o", "rank"]).itertuples()
    ]
    return headers, rows


def rank_histogram_rows(records: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Per method and system (splits pooled), the rank histogram of the truth among the
    members, as shares of the entries in each of the S + 1 bins (a flat histogram is
    1 / (S + 1) everywhere); methods whose trials differ in S get one row per S."""
    frame = latest(records_frame(records))
    if frame.empty or "m.rank_histogram" not in frame:
        return ["method", "system", "S", "rank shares (lowest rank first)"], []
    frame = frame[frame["m.rank_histogram"].map(lambda h: isinstance(h, list))]
    rows = []
    for (method, system), g in frame.groupby(["method", "system"], sort=True):
        by_members: dict[int, np.ndarray] = {}
        for counts in g["m.rank_histogram"]:
            by_members[len(counts) - 1] = by_members.get(len(counts) - 1, 0) + np.asarray(counts, dtype=float)
        for members, total in sorted(by_members.items()):
            shares = total / total.sum()
            rows.append([method, system, str(members), " ".join(f"{s:.3f}" for s in shares)])
    return ["method", "system", "S", "rank shares (lowest rank first)"], rows


COVERAGE_NOTE = (
    "Coverage of the central 50% interval of the members, mean over the trials with its 95% BCa "
    "bootstrap CI: calibrated where the CI holds 0.5, over-confident below it, under-confident above "
    "(shown from S >= 3 members; the 90% interval needs S >= 19: with fewer members the interval "
    "cannot reach its nominal level, and the cell is empty)."
)


def _coverage_cell(frame: pd.DataFrame, column: str) -> str:
    s = summarise(frame[column].to_numpy(dtype=float)) if column in frame else summarise(np.array([]))
    if s.n == 0:
        return MISSING
    return f"{s.mean:.3f} [{s.ci_low:.3f}, {s.ci_high:.3f}]"


def coverage_rows(records: list[dict]) -> tuple[list[str], list[list[str]]]:
    """One row per sampling method and condition: its members, trials, the coverage of the
    central 50% and 90% intervals with CIs where the members can reach the nominal level
    (``nominal_from``: 3 and 19; fewer show as missing), and the pooled spread-skill."""
    frame = latest(records_frame(records))
    headers = [
        "method",
        "condition",
        "members",
        "trials",
        "coverage 50% [95% CI]",
        "coverage 90% [95% CI]",
        "spread-skill",
    ]
    if frame.empty or "m.crps_kind" not in frame:
        return headers, []
    frame = frame[frame["m.crps_kind"] == ENSEMBLE]
    rows = []
    for (method, system, split), g in frame.groupby(["method", "system", "split"], sort=True):
        members = int(g["m.crps_members"].min())
        rows.append(
            [
                _label(method, bool(g["oracle"].fillna(False).any()), ""),
                f"{system} {split}",
                _members(g),
                str(len(g)),
                *[
                    _coverage_cell(g, f"m.{coverage_key(level)}")
                    if members >= nominal_from(level)
                    else MISSING
                    for level in CENTRAL_INTERVALS
                ],
                fmt(_pooled_spread_skill(g), 3),
            ]
        )
    return headers, rows


def unscored_note(records: list[dict]) -> list[str]:
    """The line naming the methods left off the CRPS view: none of their records carries the
    probabilistic scores (records made before them)."""
    scored = {r["method"] for r in records if "crps_kind" in (r.get("metrics") or {})}
    unscored = sorted({r["method"] for r in records} - scored)
    if not unscored:
        return []
    return [
        f"Not shown, their records predate the probabilistic scores (run them again): {', '.join(unscored)}."
    ]


def write_probabilistic_tables(
    records: list[dict], out_dir: Path, *, suffix: str = "", label: str = "", notes: Sequence[str] = ()
) -> list[Path]:
    """leaderboard_crps.{md,tex,html} (methods by CRPS), leaderboard_crps_conditions (every
    condition), leaderboard_rank_histograms and leaderboard_coverage (coverage with CIs);
    where no record has probabilistic scores, pages that say so. ``suffix`` and ``label``
    name another set of records' pages (e.g. the probabilistic sweep's), ``notes`` precede
    the common ones."""
    stems = {
        k: f"leaderboard_{k}{suffix}" for k in ("crps", "crps_conditions", "rank_histograms", "coverage")
    }
    titles = {
        "crps": "pidm-bench CRPS leaderboard",
        "crps_conditions": "pidm-bench CRPS by condition",
        "rank_histograms": "pidm-bench rank histograms",
        "coverage": "pidm-bench coverage and spread",
    }
    titles = {k: f"{t}{label}" for k, t in titles.items()}
    stats = probabilistic_stats(records)
    if stats.empty:
        return [
            *write_table(out_dir, stems["crps"], titles["crps"], ["method"], [], [*notes, NO_SCORES]),
            *write_table(
                out_dir,
                stems["crps_conditions"],
                titles["crps_conditions"],
                ["method"],
                [],
                [*notes, NO_SCORES],
            ),
        ]
    notes = [*notes, *NOTES, *unscored_note(records)]
    paths = write_table(out_dir, stems["crps"], titles["crps"], *crps_summary_rows(stats), notes)
    paths += write_table(
        out_dir, stems["crps_conditions"], titles["crps_conditions"], *crps_condition_rows(stats), notes
    )
    paths += write_table(
        out_dir,
        stems["rank_histograms"],
        titles["rank_histograms"],
        *rank_histogram_rows(records),
        ["Share of entries with r members below the truth, r = 0..S; flat = calibrated, U = over-confident."],
    )
    paths += write_table(
        out_dir, stems["coverage"], titles["coverage"], *coverage_rows(records), [COVERAGE_NOTE, *NOTES[2:]]
    )
    return paths

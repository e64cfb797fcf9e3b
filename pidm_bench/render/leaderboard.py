"""``pidm-bench leaderboard``: every method on every system and split."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.core.errors import BenchError
from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.render.aggregate import BEATS, BELOW, TIES
from pidm_bench.render.formats import MISSING, fmt, mean_std
from pidm_bench.science.statistics import ALPHA, significance_label
from pidm_bench.store.record_schema import SELF_REPORTED
from pidm_bench.store.results import Records, tree_clean
from pidm_bench.systems import PREMISE_SYSTEM_NAMES, SYSTEM_NAMES

ORACLE_MARK = " †"
DIRTY_MARK = " ‡"
FLOOR_MARK = " ▽"
TIE_MARK = " ≈"
SELF_REPORTED_MARK = " ◇"
# the paper's ten conditions (its suite: every default table and rank) and the six where its
# premises hold (a suite of their own, issue 31), each (system, split)
CONDITIONS = [(s, split) for s in SYSTEM_NAMES for split in TEST_SPLITS]
PREMISE_CONDITIONS = [(s, split) for s in PREMISE_SYSTEM_NAMES for split in TEST_SPLITS]
OVERALL_RANK = "overall mean rank"


def of_conditions(stats: pd.DataFrame, conditions: list[tuple[str, str]]) -> pd.DataFrame:
    """The rows of ``stats`` (columns system, split) on ``conditions``."""
    if stats.empty:
        return stats
    keep = [(s, sp) in set(conditions) for s, sp in zip(stats.system, stats.split, strict=True)]
    return stats[keep]


def _method_label(name: str, oracle: bool, dirty: bool = False, self_reported: bool = False) -> str:
    return (
        name
        + (ORACLE_MARK if oracle else "")
        + (DIRTY_MARK if dirty else "")
        + (SELF_REPORTED_MARK if self_reported else "")
    )


def _self_reported(stats: pd.DataFrame) -> pd.Series:
    """Whether each row holds self-reported records (the column exists only where a merged
    submission was read)."""
    if "self_reported" not in stats:
        return pd.Series(False, index=stats.index)
    return stats["self_reported"].fillna(0) > 0


def _marks(diverged: int, failed: int, floor_state: str | None = None) -> str:
    """The marks a cell carries: below or tied with the interpolation floor, and trials that
    did not give a finite reconstruction."""
    parts = [f"{diverged}✗" if diverged else "", f"{failed} failed" if failed else ""]
    counts = f" ({', '.join(p for p in parts if p)})" if diverged or failed else ""
    return {BELOW: FLOOR_MARK, TIES: TIE_MARK}.get(floor_state or "", "") + counts


def isolation_label(g: pd.DataFrame) -> str:
    """How a method's records in ``g`` (its rows of the statistics) were made: the isolations
    its workers ran under ('sandbox', 'process', 'in-process', several joined by '/'), and
    for a merged submission whether the harness verified it ('sandbox, verified') or took
    it as its submitter scored it ('process, self-reported')."""
    kinds = sorted(
        {k for text in g.get("isolation", pd.Series(dtype=str)).dropna() for k in str(text).split("/") if k}
    )
    label = "/".join(kinds) or MISSING
    if "self_reported" in g and g["self_reported"].fillna(0).sum() > 0:
        return f"{label}, {SELF_REPORTED}"
    if "verified" in g and g["verified"].fillna(0).sum() > 0:
        return f"{label}, verified"
    return label


def directed(p: float, direction: str) -> str:
    """A significance label with the way it points: 'p<0.001 better' / 'p=0.012 worse' / 'n.s.'."""
    label = significance_label(p)
    return f"{label} {direction}" if direction and np.isfinite(p) and p < ALPHA else label


def summary_rows(
    stats: pd.DataFrame, conditions: list[tuple[str, str]] = CONDITIONS
) -> tuple[list[str], list[list[str]]]:
    """Methods by mean rank over the suite ``conditions`` (the paper's ten by default); the
    trials that failed or diverged there; one column per condition (mean ± std RMSE, failed
    trials scored 999). Rows of other conditions in ``stats`` are left out."""
    stats = of_conditions(stats, conditions)
    present = [c for c in conditions if ((stats.system == c[0]) & (stats.split == c[1])).any()]
    headers = [
        "method",
        "mean rank",
        "floor: beats/ties/below",
        "failed",
        "diverged",
        "isolation",
        *[f"{s} {split}" for s, split in present],
    ]
    rows = []
    stats = stats.assign(is_self_reported=_self_reported(stats))
    for method, g in stats.groupby("method"):
        cells = {
            (r.system, r.split): mean_std(r.rmse_mean, r.rmse_std, 3)
            + _marks(r.diverged, r.failed, r.floor_state)
            for r in g.itertuples()
        }
        judged = g["floor_state"].dropna()
        rows.append(
            (
                float(g["rank"].mean()),
                [
                    _method_label(
                        method, bool(g.oracle.any()), bool(g.dirty.sum()), bool(g.is_self_reported.any())
                    ),
                    fmt(float(g["rank"].mean()), 2),
                    "floor"
                    if judged.empty
                    else "/".join(str(int((judged == k).sum())) for k in (BEATS, TIES, BELOW)),
                    f"{int(g.failed.sum())}/{int(g.n.sum())}",
                    f"{int(g.diverged.sum())}/{int(g.n.sum())}",
                    isolation_label(g),
                    *[cells.get(c, MISSING) for c in present],
                ],
            )
        )
    return headers, [r for _, r in sorted(rows, key=lambda x: x[0])]


def premise_summary_rows(stats: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """The premise suite's summary (``summary_rows`` over :data:`PREMISE_CONDITIONS`, its own
    mean ranks), with each method's mean rank over all sixteen conditions after its own
    (blank for a method that did not run every one of them)."""
    headers, rows = summary_rows(stats, PREMISE_CONDITIONS)
    every = of_conditions(stats, CONDITIONS + PREMISE_CONDITIONS)
    ran = every.groupby("method")["rank"].agg(["mean", "count"]) if not every.empty else pd.DataFrame()
    n = len({(s, sp) for s, sp in zip(every.system, every.split, strict=True)})
    at = headers.index("mean rank") + 1
    out = []
    for row in rows:
        method = row[0].split(" ", 1)[0]
        hit = ran.loc[method] if method in ran.index else None
        overall = fmt(float(hit["mean"]), 2) if hit is not None and hit["count"] == n else MISSING
        out.append([*row[:at], overall, *row[at:]])
    return [*headers[:at], OVERALL_RANK, *headers[at:]], out


def condition_rows(stats: pd.DataFrame, reference: str) -> tuple[list[str], list[list[str]]]:
    headers = [
        "system",
        "split",
        "method",
        "RMSE mean ± std",
        "median",
        "95% CI",
        "rank",
        "diverged",
        "failed",
        "n",
        "isolation",
        "MLE rec. (truth)",
        "MAPE % (mean)",
        f"vs {reference} (Holm)",
    ]
    rows = []
    order = {c: i for i, c in enumerate(CONDITIONS + PREMISE_CONDITIONS)}
    stats = stats.assign(
        _o=[order.get((s, sp), 99) for s, sp in zip(stats.system, stats.split, strict=True)],
        is_self_reported=_self_reported(stats),
    )
    mape_cols = [c for c in stats.columns if c.startswith("mape.")]
    for r in stats.sort_values(["_o", "rank"]).itertuples():
        mape = [stats.loc[r.Index, c] for c in mape_cols if not np.isnan(stats.loc[r.Index, c])]
        rows.append(
            [
                r.system,
                r.split,
                _method_label(r.method, r.oracle, bool(r.dirty), r.is_self_reported),
                mean_std(r.rmse_mean, r.rmse_std) + _marks(0, 0, r.floor_state),
                fmt(r.rmse_median),
                f"[{fmt(r.rmse_ci_low, 3)}, {fmt(r.rmse_ci_high, 3)}]",
                fmt(r.rank, 0),
                str(r.diverged),
                str(r.failed),
                str(r.n),
                isolation_label(stats.loc[[r.Index]]),
                f"{fmt(r.mle_reconstruction, 3)} ({fmt(r.mle_truth, 3)})",
                fmt(float(np.mean(mape)), 2) if mape else MISSING,
                directed(getattr(r, "p_holm", np.nan), getattr(r, "direction_vs_reference", "")),
            ]
        )
    return headers, rows


def dirty_note(records: list[dict], require_clean: bool = False) -> list[str]:
    """The line a page carries about records made from an uncommitted tree; with
    ``require_clean`` such records are refused (a BenchError naming how many and whose)."""
    dirty = [r for r in records if tree_clean(r) is False]
    if not dirty:
        return []
    methods = sorted({r["method"] for r in dirty})
    if require_clean:
        raise BenchError(
            f"{len(dirty)} records ({', '.join(methods)}) were made from a tree with uncommitted changes; "
            "rerun them from a clean commit or render without --require-clean"
        )
    return [
        f"{DIRTY_MARK.strip()} {len(dirty)} records ({', '.join(methods)}) were made from a tree with "
        "uncommitted changes: they cannot be reproduced from their commit."
    ]


def self_reported_note(records: list[dict]) -> list[str]:
    """The line a page carries about records merged from a bundle no one has verified."""
    merged = [r for r in records if r["provenance"].get("verification") == SELF_REPORTED]
    if not merged:
        return []
    methods = sorted({r["method"] for r in merged})
    return [
        f"{SELF_REPORTED_MARK.strip()} self-reported: {len(merged)} records ({', '.join(methods)}) were "
        "merged from a submitted bundle as its submitter scored them; nothing was rerun or rescored."
    ]


def leaderboard_notes(
    records: Records, results_dir: Path, profile: str, reference: str, require_clean: bool = False
) -> list[str]:
    """The notes every leaderboard page carries: how it is scored, what the marks mean, what
    was read and what was left out."""
    return [
        f"profile {profile}; RMSE in physical units over all L x D entries, the paper's scoring "
        "(non-finite -> 999, clipped at 1e6; a failed or timed-out trial also scores 999, so it counts "
        "in the mean and the rank); std with ddof 1; 95% CI by BCa bootstrap.",
        f"{ORACLE_MARK.strip()} oracle: given the true parameters. ✗ diverged trials; 'failed': trials "
        "whose every attempt failed (the method raised, hung past the timeout, died or returned "
        "a bad output). "
        f"By condition, last column: paired two-sided Wilcoxon signed-rank test against {reference}, "
        "Holm-adjusted over the methods of the condition.",
        "Floor: each method against the better of linear-interp and cubic-spline on that condition, "
        f"paired (Wilcoxon, Holm over the methods of the condition, below {ALPHA:g}, the ratio of means and "
        f"the median difference the same way): {FLOOR_MARK.strip()} significantly worse than the floor, "
        f"{TIE_MARK.strip()} no detectable difference from it (so not above it); 'floor: beats/ties/below' "
        "counts the conditions.",
        "Isolation: where each method's workers ran (sandbox: bubblewrap, no network, no held-out "
        "files, an allow-list of what it may read; process: a worker process without capabilities; "
        "in-process: trusted code only). Only the harness's own sandboxed runs, and submissions it "
        "verified, are believed; a merged submission it did not verify carries "
        f"{SELF_REPORTED_MARK.strip()}.",
        f"{len(records)} trial records read from {Path(results_dir) / profile}.",
        *records.notes(),
        *dirty_note(records, require_clean),
        *self_reported_note(records),
    ]

"""From per-trial records to per-condition statistics."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pidm_bench.core.kinds import DIVERGED, FAILED
from pidm_bench.science.statistics import holm, summarise, wilcoxon_paired
from pidm_bench.store.dynamics_card import DynamicsCard
from pidm_bench.store.record_schema import SELF_REPORTED
from pidm_bench.store.results import SCORE, latest, records_frame

# the interpolation floors: a method above the better of them on a condition is broken there
FLOORS = ("linear-interp", "cubic-spline")


def condition_stats(records: list[dict], reference: str | None = None) -> pd.DataFrame:
    """One row per method, system and split: RMSE summary (paper scoring, failed trials at
    999), divergences, failures, trials from an uncommitted tree (``dirty``), the better
    interpolation floor of the condition and whether the method is above it
    (``below_floor``), Lyapunov and MAPE means, rank in the condition, and the paired Wilcoxon
    p-value against ``reference`` on the trials both have (``p_vs_reference``), with its
    Holm adjustment over the methods of the condition (``p_holm``)."""
    frame = latest(records_frame(records))
    if frame.empty:
        return pd.DataFrame()
    rows = []
    for (method, system, split), g in frame.groupby(["method", "system", "split"], sort=False):
        scored = g[g["status"] != FAILED]  # the trials that have metrics beyond the score
        s = summarise(g[SCORE].to_numpy(dtype=float))
        row = {
            "method": method,
            "system": system,
            "split": split,
            "n": int(len(g)),
            "diverged": int((g["status"] == DIVERGED).sum()),
            "failed": int((g["status"] == FAILED).sum()),
            "oracle": bool(g["oracle"].fillna(False).any()),
            **{f"rmse_{k}": v for k, v in s.as_dict().items() if k != "n"},
            "mle_reconstruction": _nanmean(scored, "m.mle_reconstruction"),
            "mle_truth": _nanmean(scored, "m.mle_truth"),
            "nrmse": _nanmean(scored, "m.nrmse"),
            "rmse_unobserved": _nanmean(scored, "m.rmse_unobserved"),
            "reconstruct_seconds": _nanmean(g, "t.reconstruct_seconds"),
            "fit_seconds": _nanmean(g, "t.fit_seconds"),
            "errors": "; ".join(sorted(set(g["error"].dropna().astype(str))))[:300],
            "dirty": int(g["tree_clean"].eq(False).sum()) if "tree_clean" in g else 0,
            # a column only where a merged submission is read: official pages stay as they were
            **(
                {"self_reported": int(g["verification"].eq(SELF_REPORTED).sum())}
                if "verification" in g
                else {}
            ),
        }
        for col in [c for c in g.columns if c.startswith("m.mape.") or c.startswith("m.mape_midpoint.")]:
            row[col[2:]] = _nanmean(scored, col)
        rows.append(row)
    stats = pd.DataFrame(rows)
    stats["rank"] = stats.groupby(["system", "split"])["rmse_mean"].rank(method="min")
    floors = stats[stats["method"].isin(FLOORS)].groupby(["system", "split"])["rmse_mean"].min()
    stats["floor_rmse"] = [floors.get((r.system, r.split), np.nan) for r in stats.itertuples()]
    # a method whose mean RMSE is above the better interpolation floor (floors themselves: NaN)
    stats["below_floor"] = [
        np.nan if r.method in FLOORS or not np.isfinite(r.floor_rmse) else float(r.rmse_mean > r.floor_rmse)
        for r in stats.itertuples()
    ]
    if reference is not None:
        stats["p_vs_reference"] = [
            _paired_p(frame, r.method, reference, r.system, r.split) for r in stats.itertuples()
        ]
        # every method of a condition is tested against the same reference: a family
        stats["p_holm"] = stats.groupby(["system", "split"])["p_vs_reference"].transform(
            lambda p: holm(p.tolist())
        )
    return stats


def _nanmean(frame: pd.DataFrame, column: str) -> float:
    if column not in frame or frame[column].isna().all():
        return float("nan")
    return float(np.nanmean(frame[column].to_numpy(dtype=float)))


def _paired_p(frame: pd.DataFrame, method: str, reference: str, system: str, split: str) -> float:
    if method == reference:
        return float("nan")
    cond = frame[(frame["system"] == system) & (frame["split"] == split)]
    a = cond[cond["method"] == method].set_index("trial")[SCORE]
    b = cond[cond["method"] == reference].set_index("trial")[SCORE]
    common = a.index.intersection(b.index)
    return wilcoxon_paired(a.loc[common].to_numpy(dtype=float), b.loc[common].to_numpy(dtype=float))


def truth_mle(stats: pd.DataFrame, system: str, split: str) -> float:
    """The ground truth's mean MLE on a condition (the same for every method that ran it)."""
    if stats.empty:
        return float("nan")
    hit = stats[(stats.system == system) & (stats.split == split)]["mle_truth"].dropna()
    return float(hit.iloc[0]) if len(hit) else float("nan")


def condition_row(stats: pd.DataFrame, method: str, system: str, split: str) -> pd.Series | None:
    """The statistics of one method on one condition, or None where it has no results."""
    if stats is None or stats.empty:
        return None
    hit = stats[(stats.method == method) & (stats.system == system) & (stats.split == split)]
    return None if hit.empty else hit.iloc[0]


def spectral_regimes(cards: dict[str, DynamicsCard]) -> dict[tuple[str, str, int], str]:
    """(system, split, trial) -> the regime its Lyapunov spectrum gives (dynamics cards)."""
    return {
        (system, split, int(trial)): label
        for system, card in cards.items()
        for split, labels in card.labels.items()
        for trial, label in labels.items()
    }

"""From per-trial records to per-condition statistics."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pidm_bench.core.kinds import DIVERGED, FAILED
from pidm_bench.render.grading import CONTRADICTS, SUPPORTS, Contrast, outcome
from pidm_bench.science.statistics import holm, summarise, wilcoxon_paired
from pidm_bench.store.dynamics_card import DynamicsCard
from pidm_bench.store.record_schema import SELF_REPORTED, VERIFIED
from pidm_bench.store.results import SCORE, latest, records_frame

# the interpolation floors: a method above the better of them on a condition is broken there
FLOORS = ("linear-interp", "cubic-spline")


def condition_stats(records: list[dict], reference: str | None = None) -> pd.DataFrame:
    """One row per method, system and split: RMSE summary (paper scoring, failed trials at
    999), divergences, failures, trials from an uncommitted tree (``dirty``), the better
    interpolation floor of the condition (``floor_method``, ``floor_rmse``) and whether the
    method beats it, ties it or is below it by a paired test (``floor_state``), Lyapunov and
    MAPE means, rank in the condition, and the paired Wilcoxon p-value against ``reference``
    on the trials both have (``p_vs_reference``), its direction (``direction_vs_reference``)
    and its Holm adjustment over the methods of the condition (``p_holm``)."""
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
            # how the trials ran: the isolations of the method's workers, as they recorded them
            "isolation": "/".join(sorted(set(g["isolation"].dropna().astype(str))))
            if "isolation" in g
            else "",
            # columns only where a merged submission is read: official pages stay as they were
            **(
                {
                    "self_reported": int(g["verification"].eq(SELF_REPORTED).sum()),
                    "verified": int(g["verification"].eq(VERIFIED).sum()),
                }
                if "verification" in g
                else {}
            ),
        }
        for col in [c for c in g.columns if c.startswith("m.mape.") or c.startswith("m.mape_midpoint.")]:
            row[col[2:]] = _nanmean(scored, col)
        rows.append(row)
    stats = pd.DataFrame(rows)
    stats["rank"] = stats.groupby(["system", "split"])["rmse_mean"].rank(method="min")
    floors = stats[stats["method"].isin(FLOORS)].sort_values("rmse_mean").groupby(["system", "split"]).first()
    stats["floor_rmse"] = [floors["rmse_mean"].get((r.system, r.split), np.nan) for r in stats.itertuples()]
    stats["floor_method"] = [floors["method"].get((r.system, r.split)) for r in stats.itertuples()]
    stats["floor_state"] = _floor_states(frame, stats)
    if reference is not None:
        tests = [_paired(frame, r.method, reference, r.system, r.split) for r in stats.itertuples()]
        stats["p_vs_reference"] = [t[0] for t in tests]
        stats["direction_vs_reference"] = [t[1] for t in tests]
        # every method of a condition is tested against the same reference: a family
        stats["p_holm"] = stats.groupby(["system", "split"])["p_vs_reference"].transform(
            lambda p: holm(p.tolist())
        )
    return stats


BEATS, TIES, BELOW = "beats", "ties", "below"  # a method against its condition's interpolation floor


def _floor_states(frame: pd.DataFrame, stats: pd.DataFrame) -> list[str | None]:
    """Each method against the better interpolation floor of its condition, by the verdict's
    rule for a difference (paired Wilcoxon, Holm over the methods of the condition; the
    direction of the ratio of means and of the median difference together): beats, ties or
    below; None for the floors themselves and where no floor ran."""
    states: list[str | None] = [None] * len(stats)
    for _, g in stats.groupby(["system", "split"]):
        judged = [i for i in g.index if g.at[i, "method"] not in FLOORS and g.at[i, "floor_method"]]
        contrasts = []
        for i in judged:
            x, y = _common(
                frame, stats.at[i, "method"], stats.at[i, "floor_method"], g.at[i, "system"], g.at[i, "split"]
            )
            ratio = float(x.mean() / y.mean()) if len(x) and y.mean() > 0 else float("nan")
            shift = float(np.median(x - y)) if len(x) else None
            contrasts.append((i, ratio, wilcoxon_paired(x, y) if len(x) >= 2 else float("nan"), shift))
        adjusted = holm([c[2] for c in contrasts])
        for (i, ratio, _, shift), p in zip(contrasts, adjusted, strict=True):
            unit = Contrast("floor", ratio, ratio, ratio, p, "lower", shift)
            found = outcome(unit)
            states[stats.index.get_loc(i)] = (
                BEATS if found == SUPPORTS else BELOW if found == CONTRADICTS else TIES
            )
    return states


def _common(frame: pd.DataFrame, a: str, b: str, system: str, split: str) -> tuple[np.ndarray, np.ndarray]:
    """``a``'s and ``b``'s scores on the trials of a condition both have."""
    cond = frame[(frame["system"] == system) & (frame["split"] == split)]
    x = cond[cond["method"] == a].set_index("trial")[SCORE]
    y = cond[cond["method"] == b].set_index("trial")[SCORE]
    common = x.index.intersection(y.index)
    return x.loc[common].to_numpy(dtype=float), y.loc[common].to_numpy(dtype=float)


def _nanmean(frame: pd.DataFrame, column: str) -> float:
    if column not in frame or frame[column].isna().all():
        return float("nan")
    return float(np.nanmean(frame[column].to_numpy(dtype=float)))


def _paired(frame: pd.DataFrame, method: str, reference: str, system: str, split: str) -> tuple[float, str]:
    """The paired Wilcoxon p of ``method`` against ``reference`` and which way it points
    ('better' or 'worse': the ratio of means; '' for the reference itself)."""
    if method == reference:
        return float("nan"), ""
    x, y = _common(frame, method, reference, system, split)
    if not len(x):
        return float("nan"), ""
    return wilcoxon_paired(x, y), "better" if x.mean() < y.mean() else "worse"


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

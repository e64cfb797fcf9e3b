"""``pidm-bench leaderboard``: every method on every system and split."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.render.aggregate import SCORE, condition_stats, latest
from pidm_bench.render.formats import MISSING, fmt, mean_std, write_table
from pidm_bench.results import load_records, records_frame
from pidm_bench.statistics import significance_label
from pidm_bench.systems import SYSTEM_NAMES

ORACLE_MARK = " †"
CONDITIONS = [(s, split) for s in SYSTEM_NAMES for split in ("id", "ood")]


def _method_label(name: str, oracle: bool) -> str:
    return name + (ORACLE_MARK if oracle else "")


def _marks(diverged: int, failed: int) -> str:
    """The marks a cell carries for trials that did not give a finite reconstruction."""
    parts = [f"{diverged}✗" if diverged else "", f"{failed} failed" if failed else ""]
    return f" ({', '.join(p for p in parts if p)})" if diverged or failed else ""


def summary_rows(stats: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """Methods by mean rank; the trials that failed or diverged over all conditions; one
    column per condition (mean ± std RMSE, failed trials scored 999)."""
    present = [c for c in CONDITIONS if ((stats.system == c[0]) & (stats.split == c[1])).any()]
    headers = ["method", "mean rank", "failed", "diverged", *[f"{s} {split}" for s, split in present]]
    rows = []
    for method, g in stats.groupby("method"):
        cells = {
            (r.system, r.split): mean_std(r.rmse_mean, r.rmse_std, 3) + _marks(r.diverged, r.failed)
            for r in g.itertuples()
        }
        rows.append(
            (
                float(g["rank"].mean()),
                [
                    _method_label(method, bool(g.oracle.any())),
                    fmt(float(g["rank"].mean()), 2),
                    f"{int(g.failed.sum())}/{int(g.n.sum())}",
                    f"{int(g.diverged.sum())}/{int(g.n.sum())}",
                    *[cells.get(c, MISSING) for c in present],
                ],
            )
        )
    return headers, [r for _, r in sorted(rows, key=lambda x: x[0])]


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
        "MLE rec. (truth)",
        "MAPE % (mean)",
        f"vs {reference} (Holm)",
    ]
    rows = []
    order = {c: i for i, c in enumerate(CONDITIONS)}
    stats = stats.assign(_o=[order.get((s, sp), 99) for s, sp in zip(stats.system, stats.split, strict=True)])
    mape_cols = [c for c in stats.columns if c.startswith("mape.")]
    for r in stats.sort_values(["_o", "rank"]).itertuples():
        mape = [stats.loc[r.Index, c] for c in mape_cols if not np.isnan(stats.loc[r.Index, c])]
        rows.append(
            [
                r.system,
                r.split,
                _method_label(r.method, r.oracle),
                mean_std(r.rmse_mean, r.rmse_std),
                fmt(r.rmse_median),
                f"[{fmt(r.rmse_ci_low, 3)}, {fmt(r.rmse_ci_high, 3)}]",
                fmt(r.rank, 0),
                str(r.diverged),
                str(r.failed),
                str(r.n),
                f"{fmt(r.mle_reconstruction, 3)} ({fmt(r.mle_truth, 3)})",
                fmt(float(np.mean(mape)), 2) if mape else MISSING,
                significance_label(getattr(r, "p_holm", np.nan)),
            ]
        )
    return headers, rows


def boxplots(records: list[dict], out_dir: Path) -> list[str]:
    """RMSE box plots per condition (needs matplotlib; skipped without it)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    frame = latest(records_frame(records))
    if frame.empty:
        return []
    present = [c for c in CONDITIONS if ((frame.system == c[0]) & (frame.split == c[1])).any()]
    fig, axes = plt.subplots(
        2, (len(present) + 1) // 2, figsize=(4 * ((len(present) + 1) // 2), 7), squeeze=False
    )
    for ax, (system, split) in zip(axes.flat, present, strict=False):
        cond = frame[(frame.system == system) & (frame.split == split)]
        methods = sorted(cond.method.unique())
        ax.boxplot([cond[cond.method == m][SCORE].to_numpy(dtype=float) for m in methods])
        ax.set_xticks(range(1, len(methods) + 1), methods, rotation=60, fontsize=7)
        ax.set_yscale("log")
        ax.set_title(f"{system} {split}", fontsize=9)
    for ax in list(axes.flat)[len(present) :]:
        ax.axis("off")
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_dir / "rmse_boxplots.png", dpi=90)
    plt.close(fig)
    return ["rmse_boxplots.png"]


def write_leaderboard(
    results_dir: Path, profile: str, out_dir: Path, reference: str = "pidm-dp"
) -> list[Path]:
    records = load_records(results_dir, profile)
    stats = condition_stats(records, reference)
    notes = [
        f"profile {profile}; RMSE in physical units over all L x D entries, the paper's scoring "
        "(non-finite -> 999, clipped at 1e6; a failed or timed-out trial also scores 999, so it counts "
        "in the mean and the rank); std with ddof 1; 95% CI by BCa bootstrap.",
        f"{ORACLE_MARK.strip()} oracle: given the true parameters. ✗ diverged trials; 'failed': trials "
        "whose every attempt failed (the method raised, hung past the timeout, died or returned "
        "a bad output). "
        f"By condition, last column: paired two-sided Wilcoxon signed-rank test against {reference}, "
        "Holm-adjusted over the methods of the condition.",
        f"{len(records)} trial records read from {results_dir / profile}.",
        *records.notes(),
    ]
    if stats.empty:
        return write_table(
            out_dir,
            "leaderboard",
            "pidm-bench leaderboard",
            ["method"],
            [],
            notes + ["No results yet: run 'pidm-bench run --method M'."],
        )
    images = boxplots(records, out_dir)
    paths = write_table(out_dir, "leaderboard", "pidm-bench leaderboard", *summary_rows(stats), notes, images)
    paths += write_table(
        out_dir,
        "leaderboard_conditions",
        "pidm-bench leaderboard by condition",
        *condition_rows(stats, reference),
        notes,
        images,
    )
    stats.to_csv(out_dir / "leaderboard_stats.csv", index=False)
    return [*paths, out_dir / "leaderboard_stats.csv"]

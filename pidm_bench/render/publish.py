"""``pidm-bench leaderboard``: the leaderboard's tables, the observation grid and the site
around them, written in one go. The top of rendering: records -> aggregates -> tables and
verdict -> pages -> site -> here; nothing below imports it."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pidm_bench.render.aggregate import condition_stats
from pidm_bench.render.formats import write_table
from pidm_bench.render.grid import write_grid
from pidm_bench.render.leaderboard import condition_rows, leaderboard_notes, summary_rows
from pidm_bench.render.probabilistic import write_probabilistic_tables
from pidm_bench.render.site.build import write_site
from pidm_bench.store.results import load_records


def write_leaderboard_tables(
    stats: pd.DataFrame, notes: list[str], *, out_dir: Path, reference: str
) -> list[Path]:
    """leaderboard.{md,tex} (the summary), leaderboard_conditions.{md,tex} (every condition)
    and leaderboard_stats.csv, from the records' statistics ``stats`` (p-values against
    ``reference``) with ``notes`` under each table."""
    if stats.empty:
        return write_table(
            out_dir,
            "leaderboard",
            "pidm-bench leaderboard",
            ["method"],
            [],
            notes + ["No results yet: run 'pidm-bench run --method M'."],
            html=False,
        )
    paths = write_table(
        out_dir, "leaderboard", "pidm-bench leaderboard", *summary_rows(stats), notes, html=False
    )
    paths += write_table(
        out_dir,
        "leaderboard_conditions",
        "pidm-bench leaderboard by condition",
        *condition_rows(stats, reference),
        notes,
        html=False,
    )
    stats.to_csv(out_dir / "leaderboard_stats.csv", index=False)
    return [*paths, out_dir / "leaderboard_stats.csv"]


def write_leaderboard(
    results_dir: Path, profile: str, out_dir: Path, reference: str = "pidm-dp", require_clean: bool = False
) -> list[Path]:
    """The leaderboard's tables (``write_leaderboard_tables``, and the CRPS view:
    ``render.probabilistic``), the observation grid and the
    static site around them (``pidm_bench.render.site``: its HTML pages, figures and cost
    table)."""
    records = load_records(results_dir, profile)
    stats = condition_stats(records, reference)
    notes = leaderboard_notes(records, results_dir, profile, reference, require_clean)
    paths = write_leaderboard_tables(stats, notes, out_dir=out_dir, reference=reference)
    paths += write_probabilistic_tables(records, out_dir)  # the CRPS view beside the RMSE one
    paths += write_grid(results_dir, profile, out_dir)  # before the site, whose index links it
    return paths + write_site(
        results_dir, profile, out_dir, reference, records=records, stats=stats, notes=notes
    )

"""``pidm-bench leaderboard``: the leaderboard's tables, the observation grid and the site
around them, written in one go. The top of rendering: records -> aggregates -> tables and
verdict -> pages -> site -> here; nothing below imports it."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pidm_bench.render.aggregate import condition_stats
from pidm_bench.render.formats import write_table
from pidm_bench.render.grid import PREMISE_GRID, write_grid
from pidm_bench.render.leaderboard import (
    CONDITIONS,
    PREMISE_CONDITIONS,
    condition_rows,
    leaderboard_notes,
    of_conditions,
    premise_summary_rows,
    summary_rows,
)
from pidm_bench.render.probabilistic import SWEEP_NOTE, sweep_records, write_probabilistic_tables
from pidm_bench.render.site.build import write_site
from pidm_bench.store.results import load_records
from pidm_bench.systems import PREMISE_SYSTEM_NAMES, SYSTEM_NAMES


def write_leaderboard_tables(
    stats: pd.DataFrame,
    notes: list[str],
    *,
    out_dir: Path,
    reference: str,
    premise_notes: list[str] | None = None,
) -> list[Path]:
    """leaderboard.{md,tex} (the summary of the paper's ten conditions),
    leaderboard_conditions.{md,tex} (each of them), the premise suite's
    leaderboard_premise{,_conditions}.{md,tex} where it has results, and
    leaderboard_stats.csv (both suites), from the records' statistics ``stats`` (p-values
    against ``reference``) with ``notes`` (``premise_notes`` under the premise suite's)
    under each table."""
    premise_notes = notes if premise_notes is None else premise_notes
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
        *condition_rows(of_conditions(stats, CONDITIONS), reference),
        notes,
        html=False,
    )
    premise = of_conditions(stats, PREMISE_CONDITIONS)
    if not premise.empty:
        paths += write_table(
            out_dir,
            "leaderboard_premise",
            "pidm-bench: where the paper's premises hold",
            *premise_summary_rows(stats),
            premise_notes,
            html=False,
        )
        paths += write_table(
            out_dir,
            "leaderboard_premise_conditions",
            "pidm-bench: where the paper's premises hold, by condition",
            *condition_rows(premise, reference),
            premise_notes,
            html=False,
        )
    stats.to_csv(out_dir / "leaderboard_stats.csv", index=False)  # both suites, every number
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
    paper = records.of_systems(SYSTEM_NAMES)
    notes = leaderboard_notes(paper, results_dir, profile, reference, require_clean)
    premise = records.of_systems(PREMISE_SYSTEM_NAMES)
    premise_notes = leaderboard_notes(premise, results_dir, profile, reference, require_clean)
    paths = write_leaderboard_tables(
        stats, notes, out_dir=out_dir, reference=reference, premise_notes=premise_notes
    )
    paths += write_probabilistic_tables(paper, out_dir)  # the CRPS view beside the RMSE one
    sweep = sweep_records(results_dir, profile)
    if sweep:
        label = ": the probabilistic sweep (K = 8)"
        paths += write_probabilistic_tables(sweep, out_dir, suffix="_k8", label=label, notes=[SWEEP_NOTE])
    paths += write_grid(results_dir, profile, out_dir)  # before the site, whose index links it
    if premise:  # the premise suite's grid, where its records are
        title = "The observation grid where the paper's premises hold"
        paths += write_grid(
            results_dir, profile, out_dir, systems=PREMISE_SYSTEM_NAMES, stem=PREMISE_GRID, title=title
        )
    return paths + write_site(
        results_dir, profile, out_dir, reference, records=records, stats=stats, notes=notes
    )

"""Writing the whole site from the records (``write_site``): the top of the site's modules,
which each write their own pages and import nothing of this one."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

import pidm_bench.render.site.figures as figures
from pidm_bench.render.aggregate import condition_stats
from pidm_bench.render.leaderboard import CONDITIONS, PREMISE_CONDITIONS, leaderboard_notes, of_conditions
from pidm_bench.render.site.index import write_index_page
from pidm_bench.render.site.inputs import SiteInputs
from pidm_bench.render.site.leaderboard import ablation_figures, write_leaderboard_pages, write_premise_page
from pidm_bench.render.site.method import write_method_page
from pidm_bench.render.site.system import write_system_page
from pidm_bench.store.results import Records, latest, load_records, records_frame
from pidm_bench.systems import PREMISE_SYSTEM_NAMES, SYSTEM_NAMES


def write_site(
    results_dir: Path,
    profile: str,
    out_dir: Path,
    reference: str = "pidm-dp",
    *,
    records: Records | None = None,
    stats: pd.DataFrame | None = None,
    notes: list[str] | None = None,
) -> list[Path]:
    """Write the site for the records of ``profile`` under ``results_dir`` into ``out_dir``
    (p-values against ``reference``); returns every file written. ``records``, ``stats`` and
    ``notes`` are what ``write_leaderboard`` already read and computed (read again when not
    given). A BenchError naming the fix where matplotlib is missing."""
    figures.pyplot()  # fail before writing anything
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    records = load_records(results_dir, profile) if records is None else records
    stats = condition_stats(records, reference) if stats is None else stats
    # every page but the premise suite's is of the paper's ten conditions
    paper_records = records.of_systems(SYSTEM_NAMES)
    if notes is None:
        notes = leaderboard_notes(paper_records, results_dir, profile, reference)
    paper = of_conditions(stats, CONDITIONS)
    inputs = SiteInputs(results_dir, profile, out_dir, reference, paper_records, paper, notes)
    premise_records = records.of_systems(PREMISE_SYSTEM_NAMES)
    premise = SiteInputs(
        results_dir,
        profile,
        out_dir,
        reference,
        premise_records,
        of_conditions(stats, PREMISE_CONDITIONS),
        leaderboard_notes(premise_records, results_dir, profile, reference),
        PREMISE_SYSTEM_NAMES,
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    if not paper.empty:
        ablation = ablation_figures(inputs)
        colors = figures.method_colors(
            [*inputs.methods, *(m for m in premise.methods if m not in inputs.methods)]
        )
        paths += [out_dir / f.src for f in ablation.values()]
        paths += write_leaderboard_pages(inputs, ablation, premise=not premise.stats.empty)
        for system in inputs.systems:
            paths += write_system_page(inputs, system, colors)
        for method in inputs.methods:
            paths += write_method_page(inputs, method, ablation.get(method))
        if not premise.stats.empty:
            paths += write_premise_page(premise, stats)
            for system in premise.systems:
                paths += write_system_page(premise, system, colors)
            for method in [m for m in premise.methods if m not in inputs.methods]:  # its page, from there
                paths += write_method_page(premise, method, None)
    paths += write_index_page(inputs, verdict_frame=latest(records_frame(records)))
    _remove_stale(out_dir, paths)
    return paths


# the folders whose pages only the site writes: a page there it did not write this time is from
# an earlier render (a method since removed) and would otherwise stay linked from the index.
# (figures/ is shared: other renderers draw there too, and an unlinked figure does no harm.)
_OWNED = ("systems", "methods", "dynamics")  # (dynamics/: its .html only; the cards are pidm-bench dynamics')


def _remove_stale(out_dir: Path, written: list[Path]) -> None:
    keep = {p.resolve() for p in written}
    for folder in _OWNED:
        for path in (out_dir / folder).glob("*.html"):
            if path.resolve() not in keep:
                path.unlink()

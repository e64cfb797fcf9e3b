"""The leaderboard's pages: the summary (``leaderboard.html``), every condition
(``leaderboard_conditions.html``), the cost of each method (``leaderboard_cost.html``,
also as Markdown and LaTeX, with the accuracy-against-cost figure), the ablation curves,
and the suite where the paper's premises hold (``leaderboard_premise.html``).

The rows are those of ``pidm_bench.render.leaderboard`` (the Markdown and LaTeX tables), so
the site and the documents never disagree; the site adds links, the best value of each
column in bold, and the figures.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

import pidm_bench.render.site.figures as figures
from pidm_bench.render.formats import MISSING, PAPER_METHOD, HtmlTable, fmt, write_table
from pidm_bench.render.grid import PREMISE_GRID
from pidm_bench.render.leaderboard import (
    CONDITIONS,
    OVERALL_RANK,
    PREMISE_CONDITIONS,
    condition_rows,
    premise_summary_rows,
    summary_rows,
)
from pidm_bench.render.site.inputs import (
    SiteInputs,
    ablation_curves,
    condition_data,
    condition_name,
    method_label,
    slug,
)
from pidm_bench.render.site.page import Figure, Figures, Link, Links, Notes, Section, Table, write_page
from pidm_bench.render.site.ranks import rank_test
from pidm_bench.systems import get_system

# the columns of the condition tables whose lowest value is the best
_LOWEST = ("RMSE mean ± std", "median", "rank", "diverged", "failed", "MAPE % (mean)")
COST_HEADERS = [
    "method",
    "fit s per system (mean)",
    "fit s (slowest system)",
    "reconstruct s per trajectory",
    "parameters (largest model)",
    "peak memory MB (largest)",
    "mean rank",
    "device",
]
COST_NOTES = [
    "Fit: wall seconds to fit one system's model, as measured when it was fitted (a model loaded from "
    "the cache or shipped with the package keeps that time); 0 for a method that learns nothing.",
    "Reconstruct: the wall time of a batch divided by its size, mean over every trial.",
    "Parameters: trainable parameters of the method's model, the largest of its per-system models (the "
    "system in brackets: Lorenz-96's 20 channels make the widest); peak memory: the largest peak resident "
    f"memory of the method's worker process, over the systems. {MISSING}: not recorded (records made "
    "before these fields, or a method without a model).",
    "Times are from the machine and device in each record's provenance (the method's page names them).",
]


def method_href(method: str) -> str:
    return f"methods/{slug(method)}.html"


def system_href(system: str) -> str:
    return f"systems/{system}.html"


def _linked(rows: list[list[str]], column: int, href: Callable[[str], str]) -> list[list[str | None]]:
    """Links for the cells of one column (``href`` of the cell's text), none elsewhere."""
    return [[href(row[column]) if j == column else None for j in range(len(row))] for row in rows]


def without(headers: list[str], rows: list[list[str]], *names: str) -> tuple[list[str], list[list[str]]]:
    """A table without the columns ``names`` (what a page's context already says)."""
    keep = [i for i, h in enumerate(headers) if h not in names]
    return [headers[i] for i in keep], [[row[i] for i in keep] for row in rows]


def method_table(
    inputs: SiteInputs,
    headers: list[str],
    rows: list[list[str]],
    best: dict[str, str],
    column_data: dict[str, dict[str, str]] | None = None,
) -> HtmlTable:
    """A table of one method per row (its label first): each name links its page, the
    paper's method is marked, and each row carries what the filters read (oracle, learned)."""
    return HtmlTable(
        headers,
        rows,
        best,
        _linked(rows, 0, lambda c: method_href(method_label(c))),
        marked=PAPER_METHOD,
        row_data=[inputs.method_data.get(method_label(r[0]), {}) for r in rows],
        column_data=column_data or {},
    )


def summary_table(inputs: SiteInputs) -> HtmlTable:
    """Methods by mean rank over the paper's ten conditions, one column per condition (mean
    ± std RMSE), each condition named as the site names it."""
    headers, rows = with_tie_groups(inputs, *summary_rows(inputs.stats))
    return _summary(inputs, headers, rows, CONDITIONS, "Methods by mean rank over the paper's conditions")


def premise_table(inputs: SiteInputs, every: pd.DataFrame) -> HtmlTable:
    """The premise suite's methods by their mean rank over its six conditions, with the
    overall mean rank over all sixteen (``every``: the statistics of both suites)."""
    headers, rows = premise_summary_rows(every)
    caption = "Methods by mean rank over the conditions where the paper's premises hold"
    return _summary(inputs, headers, rows, PREMISE_CONDITIONS, caption)


def _summary(
    inputs: SiteInputs,
    headers: list[str],
    rows: list[list[str]],
    conditions: list[tuple[str, str]],
    caption: str,
) -> HtmlTable:
    names = {f"{system} {split}": (system, split) for system, split in conditions}
    columns = {condition_name(*names[h]): condition_data(*names[h]) for h in headers if h in names}
    headers = [condition_name(*names[h]) if h in names else h for h in headers]
    headers, rows, steady = without_steady(headers, rows)
    best = {"mean rank": "min", OVERALL_RANK: "min", "failed": "min", "diverged": "min"}
    best |= {h: "min" for h in columns}
    table = method_table(inputs, headers, rows, {h: v for h, v in best.items() if h in headers}, columns)
    table.caption = caption + steady
    return table


# columns left out of a table where every row holds the same value (its caption says the value)
STEADY = ("failed", "diverged", "isolation", "n")


def without_steady(headers: list[str], rows: list[list[str]]) -> tuple[list[str], list[list[str]], str]:
    """The table without the columns of ``STEADY`` that hold one value in every row, and the
    words that say it ("; every method: failed 0/300, diverged 0/300"; "" where none)."""
    steady = [h for h in STEADY if h in headers and len({r[headers.index(h)] for r in rows}) == 1 and rows]
    said = ", ".join(f"{h} {rows[0][headers.index(h)]}" for h in steady)
    headers, rows = without(headers, rows, *steady)
    return headers, rows, f"; every method: {said}" if said else ""


TIE_HEADER = "tied groups (Nemenyi)"
TIE_NOTE = (
    f"{TIE_HEADER}: methods that share a letter are not told apart by their mean ranks over the "
    "conditions (Friedman test, then Nemenyi's critical difference; the index draws the diagram)."
)


def with_tie_groups(
    inputs: SiteInputs, headers: list[str], rows: list[list[str]]
) -> tuple[list[str], list[list[str]]]:
    """The summary with a column after the mean rank: the letter of every tied group a
    method is in (a: the group of the best ranks), a letter of its own where it ties none."""
    test = rank_test(inputs.stats)
    if test is None or "mean rank" not in headers:
        return headers, rows
    groups = list(test.groups)
    groups += [[m] for m in test.mean_ranks if not any(m in g for g in groups)]
    groups.sort(key=lambda g: min(test.mean_ranks[m] for m in g))
    letters = {m: "".join(chr(ord("a") + i) for i, g in enumerate(groups) if m in g) for m in test.mean_ranks}
    at = headers.index("mean rank") + 1
    rows = [[*r[:at], letters.get(method_label(r[0]), MISSING), *r[at:]] for r in rows]
    return [*headers[:at], TIE_HEADER, *headers[at:]], rows


def condition_table(inputs: SiteInputs, system: str, split: str) -> HtmlTable:
    """One condition's methods by rank (the condition table without its system and split)."""
    headers, rows = without(
        *condition_rows(inputs.condition(system, split), inputs.reference), "system", "split"
    )
    headers, rows, steady = without_steady(headers, rows)
    best = {h: "min" for h in _LOWEST if h in headers}
    table = method_table(inputs, headers, rows, best)
    table.caption = f"{condition_name(system, split)}: methods by rank{steady}"
    # each row is of this condition too: the filters' system and split choices reach it
    table.row_data = [{**data, **condition_data(system, split)} for data in table.row_data or []]
    return table


def costs(inputs: SiteInputs) -> list[figures.Cost]:
    """Per method: mean reconstruction seconds per trajectory, mean fit seconds per system,
    mean rank (best first)."""
    frame, out = inputs.frame, []
    ranks = inputs.mean_ranks
    for method in inputs.methods:
        g = frame[frame.method == method]
        out.append(
            figures.Cost(
                method,
                _mean(g, "t.reconstruct_seconds"),
                float(_per_system(g, "t.fit_seconds").mean()),
                float(ranks[method]),
            )
        )
    return out


def _mean(g: pd.DataFrame, column: str) -> float:
    if column not in g or g[column].isna().all():
        return float("nan")
    return float(np.nanmean(g[column].to_numpy(dtype=float)))


def _per_system(g: pd.DataFrame, column: str) -> pd.Series:
    """A timing column's mean per system (NaN-free; empty where never recorded)."""
    if column not in g:
        return pd.Series(dtype=float)
    return g.groupby("system")[column].mean().dropna()


def _largest(g: pd.DataFrame, column: str, digits: int) -> str:
    """The largest value of a column over the method's records, and the system it came from."""
    if column not in g or g[column].isna().all():
        return MISSING
    row = g.loc[g[column].astype(float).idxmax()]
    value = float(row[column])
    return (f"{value:.0f}" if digits == 0 else fmt(value, digits)) + f" ({row['system']})"


def cost_rows(inputs: SiteInputs) -> list[list[str]]:
    rows = []
    for c in costs(inputs):
        g = inputs.frame[inputs.frame.method == c.method]
        fit = _per_system(g, "t.fit_seconds")
        devices = sorted(
            {str((r.get("provenance") or {}).get("device")) for r in inputs.method_records(c.method)}
        )
        rows.append(
            [
                inputs.labels[c.method],
                fmt(c.fit_seconds, 2),
                fmt(float(fit.max()), 2) if len(fit) else MISSING,
                fmt(c.reconstruct_seconds, 3),
                _largest(g, "t.parameters", 0),
                _largest(g, "t.peak_memory_mb", 0),
                fmt(c.mean_rank, 2),
                ", ".join(devices),
            ]
        )
    return rows


PREMISE_PAGE = "leaderboard_premise.html"
# written by 'pidm-bench datasets private-summary --out leaderboard/private_summary.md': the
# only thing of a private test set that is committed
PRIVATE_SUMMARY = "private_summary.md"
PREMISE_INTRO = (
    "The paper's headline is about stiff and hyperchaotic systems, and its own instances are "
    "neither (Hyper5D is periodic, its Rabinovich-Fabrikant a limit cycle). These three systems "
    "certify the premise on every test trajectory: a chaotic Rabinovich-Fabrikant, the "
    "hyperchaotic Rossler system (two positive exponents) and Hindmarsh-Rose in chaotic bursting "
    "(stiffness ratio above 100). Every method runs on them as on the paper's ten conditions, "
    "with the same profiles, caps and trials; they are ranked here on their own, beside each "
    "method's mean rank over all sixteen conditions."
)


def write_premise_page(inputs: SiteInputs, every: pd.DataFrame) -> list[Path]:
    """leaderboard_premise.html: the premise suite's summary (its own mean ranks and the
    overall one, from ``every``), one table per condition, and links to its system pages."""
    systems = [Link(system_href(s), get_system(s).title) for s in inputs.systems]
    by_condition = [
        Section(
            f"{system}-{split}",
            condition_name(system, split),
            [Table(condition_table(inputs, system, split))],
        )
        for system in inputs.systems
        for split in inputs.splits(system)
    ]
    grid = [Link(f"{PREMISE_GRID}.html", "the observation grid on these systems")]
    grid = grid if (inputs.out_dir / f"{PREMISE_GRID}.html").is_file() else []
    sections = [
        Section("summary", "Summary", [Table(premise_table(inputs, every)), Links([*systems, *grid])]),
        *by_condition,
        Section("notes", "Notes", [Notes(inputs.notes)]),
        Section("files", "The same tables as Markdown and LaTeX", [_downloads("leaderboard_premise")]),
    ]
    title = "pidm-bench: where the paper's premises hold"
    return [
        write_page(
            inputs.out_dir,
            PREMISE_PAGE,
            title,
            sections,
            PREMISE_INTRO,
            [Link("leaderboard.html", "leaderboard")],
        )
    ]


def write_leaderboard_pages(
    inputs: SiteInputs, ablation: dict[str, Figure], *, premise: bool = False
) -> list[Path]:
    """leaderboard.html (with the ablation curves ``ablation``, and a link to the premise
    suite's page where ``premise``), leaderboard_conditions.html,
    leaderboard_cost.{md,tex,html} and the accuracy-against-cost figure; returns the paths."""
    out = inputs.out_dir
    colors = figures.method_colors(inputs.methods)
    cost_path = figures.accuracy_cost(
        costs(inputs), inputs.labels, colors, out / "figures" / "accuracy-cost.svg"
    )
    cost_figure = Figure(
        "figures/accuracy-cost.svg",
        "Mean rank of each method against its reconstruction and fit time",
        "Mean rank over the conditions against seconds per reconstructed trajectory and per fit.",
    )
    rows = cost_rows(inputs)
    paths = [cost_path]
    paths += write_table(
        out, "leaderboard_cost", "pidm-bench cost", COST_HEADERS, rows, COST_NOTES, html=False
    )
    cost = method_table(inputs, COST_HEADERS, rows, {h: "min" for h in COST_HEADERS[1:7]})
    paths.append(
        write_page(
            out,
            "leaderboard_cost.html",
            "pidm-bench cost",
            [
                Section("cost", "What each method costs", [Table(cost, COST_NOTES)]),
                Section("accuracy-cost", "Accuracy against cost", [Figures([cost_figure])]),
                Section("files", "The same table as Markdown and LaTeX", [_downloads("leaderboard_cost")]),
            ],
            "Fit and reconstruction time, model size and memory of every method, beside its mean rank.",
            [Link("leaderboard.html", "leaderboard")],
        )
    )
    systems = [Link(system_href(s), get_system(s).title) for s in inputs.systems]
    sections = [
        Section("summary", "Summary", [Table(summary_table(inputs), [TIE_NOTE])]),
        Section(
            "conditions",
            "By condition",
            [Links([Link("leaderboard_conditions.html", "every condition in one page"), *systems])],
        ),
        Section(
            "cost",
            "Accuracy against cost",
            [Figures([cost_figure]), Links([Link("leaderboard_cost.html", "the cost table")])],
        ),
        Section("ablation", "Ablation", [Figures(list(ablation.values()))] if ablation else []),
        *(
            [
                Section(
                    "premise",
                    "Where the paper's premises hold",
                    [
                        Links(
                            [
                                Link(
                                    PREMISE_PAGE,
                                    "the premise suite: three systems, six conditions, their own ranks",
                                )
                            ]
                        )
                    ],
                )
            ]
            if premise
            else []
        ),
        *(
            [
                Section(
                    "private",
                    "A private test set",
                    [
                        Links(
                            [
                                Link(
                                    PRIVATE_SUMMARY,
                                    "each method on a private test set, against the public one",
                                )
                            ]
                        )
                    ],
                )
            ]
            if (out / PRIVATE_SUMMARY).is_file()
            else []
        ),
        Section("notes", "Notes", [Notes(inputs.notes)]),
        Section("files", "The same tables as Markdown, LaTeX and CSV", [_downloads("leaderboard")]),
    ]
    intro = (
        "Every method on every condition, by mean rank; the best value of each column in bold. "
        "Click a column's header to sort by it."
    )
    paths.append(write_page(out, "leaderboard.html", "pidm-bench leaderboard", sections, intro))
    by_condition = [
        Section(
            f"{system}-{split}",
            condition_name(system, split),
            [
                Table(condition_table(inputs, system, split)),
                Links([Link(system_href(system), f"the {get_system(system).title} page")]),
            ],
        )
        for system in inputs.systems
        for split in inputs.splits(system)
    ]
    paths.append(
        write_page(
            out,
            "leaderboard_conditions.html",
            "pidm-bench leaderboard by condition",
            [*by_condition, Section("notes", "Notes", [Notes(inputs.notes)])],
            "One table per system and split, methods by rank.",
            [Link("leaderboard.html", "leaderboard")],
        )
    )
    return paths


def _downloads(stem: str) -> Links:
    links = [Link(f"{stem}.md", f"{stem}.md"), Link(f"{stem}.tex", f"{stem}.tex")]
    if stem == "leaderboard_premise":
        links += [Link("leaderboard_premise_conditions.md", "leaderboard_premise_conditions.md")]
    if stem == "leaderboard":
        links += [
            Link("leaderboard_conditions.md", "leaderboard_conditions.md"),
            Link("leaderboard_conditions.tex", "leaderboard_conditions.tex"),
            Link("leaderboard_stats.csv", "leaderboard_stats.csv"),
        ]
    return Links(links)


def ablation_figures(inputs: SiteInputs) -> dict[str, Figure]:
    """The ablation curve of every ablated method (figures/ablation-<method>.svg), by method."""
    shown = {}
    for base, points in ablation_curves(inputs.ablation).items():
        curves = {}
        for system in sorted({p.system for p in points}):
            mine = [p for p in points if p.system == system]
            curves[system] = tuple(
                np.array([getattr(p, k) for p in mine]) for k in ("value", "mean", "low", "high")
            )
        name = f"figures/ablation-{slug(base)}.svg"
        figures.ablation_curve(
            curves, "lambda_base (the physics weight)", f"Ablation of {base}", inputs.out_dir / name
        )
        shown[base] = Figure(
            name,
            f"Mean RMSE of {base} against lambda_base, per system",
            f"{base}: mean RMSE on the ID trials against the physics weight lambda_base (95% CI), "
            f"{max(p.n for p in points)} trials per point.",
        )
    return shown

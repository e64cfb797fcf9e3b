"""The index (``index.html``): one paragraph on what the task is, the summary leaderboard,
the verdict on the paper's claims, and a link to every page.

The index's sections are kept as JSON (``site.json``) and rendered by
``pidm_bench.render.formats.write_index``, which every render command calls after writing
its pages: so ``pidm-bench tables`` or ``compare-paper`` run after ``leaderboard`` re-render
the index with their pages linked, and the verdict and leaderboard still on it.
"""

from __future__ import annotations

import json
from pathlib import Path

from pidm_bench.data.protocols import get_protocol
from pidm_bench.render.formats import ASSETS, SITE_DATA, HtmlTable, write_index
from pidm_bench.render.site.inputs import SiteInputs
from pidm_bench.render.site.leaderboard import summary_table
from pidm_bench.render.site.page import Link, Links, Section, Table, Text
from pidm_bench.render.verdict import HEADERS, verdict_rows
from pidm_bench.science.statistics import ALPHA
from pidm_bench.store.dynamics_card import load_cards
from pidm_bench.systems import get_system


def task_paragraph(inputs: SiteInputs) -> str:
    """What a method is asked to do here, from the records (systems, trials, protocol)."""
    systems = ", ".join(get_system(s).title for s in inputs.systems) or "none yet"
    if inputs.frame.empty:
        return (
            "pidm-bench asks a method to reconstruct the whole trajectory of a chaotic system from "
            "sparse, noisy observations of it. No results yet: run 'pidm-bench run --method M'."
        )
    protocol = get_protocol(str(inputs.frame["protocol"].mode().iloc[0]))
    trials = int(inputs.stats["n"].max())
    return (
        "pidm-bench asks a method to reconstruct the whole trajectory of a chaotic system from sparse, "
        "noisy observations of it and, where it can, the system's parameters. Every method gets the same "
        f"frozen trials: {trials} test trajectories per system and split ({systems}), ID with "
        "parameters drawn from the training ranges and OOD outside them, each observed at "
        f"{protocol.density:.0%} of its time steps with noise of standard deviation {protocol.noise_std:g} "
        f"(in units where the training data spans [-1, 1]; protocol {protocol.name}). A method is scored "
        "by the RMSE of its reconstruction against the truth in physical units, a failed trial counting "
        f"999, and ranked on each condition; profile {inputs.profile}. Below: the leaderboard, what the "
        "paper's claims come to on these trials, and every page of the site."
    )


# the verdict's columns on the index: the verdict beside the claim, where a phone shows it
VERDICT_COLUMNS = ["claim of the paper", "verdict", "effect (95% CI)", "what we test", "where", "shown in"]


def verdict_table(inputs: SiteInputs) -> HtmlTable:
    """The verdict of ``pidm_bench.render.verdict``, its columns in the order of
    ``VERDICT_COLUMNS`` (any others after them); "shown in" links the page it names where
    that page is in the site."""
    rows = verdict_rows(inputs.frame, inputs.ablation, load_cards(inputs.out_dir))
    headers = [h for h in VERDICT_COLUMNS if h in HEADERS] + [h for h in HEADERS if h not in VERDICT_COLUMNS]
    rows = [[row[HEADERS.index(h)] for h in headers] for row in rows]

    def link(header: str, cell: str) -> str | None:
        page = f"{cell}.html"
        return page if header == "shown in" and cell and (inputs.out_dir / page).is_file() else None

    hrefs = [[link(h, cell) for h, cell in zip(headers, row, strict=True)] for row in rows]
    return HtmlTable(headers, rows, hrefs=hrefs)


def write_index_page(inputs: SiteInputs) -> list[Path]:
    """``site.json`` and the index rendered from it; returns their paths and the shared files'."""
    out = inputs.out_dir
    sections = []
    if not inputs.stats.empty:
        verdict = verdict_table(inputs)
        notes = [
            "Effect sizes: ratio of mean RMSE over the same trials (< 1: the first method is more "
            "accurate) with a paired bootstrap 95% CI; 'better' needs the CI below 1 and the paired "
            f"Wilcoxon test (Holm-adjusted within the claim) below {ALPHA:g}. The reproduction report sets "
            "each of the paper's numbers beside ours (pidm-bench compare-paper)."
        ]
        sections = [
            Section(
                "leaderboard",
                "Leaderboard",
                [
                    Table(summary_table(inputs)),
                    Links([Link("leaderboard.html", "the leaderboard page: notes, cost and ablation")]),
                ],
            ),
            Section("verdict", "Verdict: the paper's claims on these trials", [Table(verdict, notes)]),
        ]
    else:
        sections = [Section("leaderboard", "Leaderboard", [Text("No results yet.")])]
    data = {"intro": task_paragraph(inputs), "sections": [s.as_dict() for s in sections]}
    (out / SITE_DATA).write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return [out / SITE_DATA, write_index(out), *[out / a for a in ASSETS]]

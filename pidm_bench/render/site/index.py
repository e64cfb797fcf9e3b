"""The index (``index.html``): the headline (what the benchmark asks, who wins without the
truth, where the paper's method ranks, how many of the paper's claims hold), one paragraph
on the task, the caveats and the marks every number is read with, the summary leaderboard,
the tied groups of the mean ranks, the verdict on the paper's claims, the downloads, the
run's provenance, how to cite, and a link to every page.

The index's sections are kept as JSON (``site.json``) and rendered by
``pidm_bench.render.formats.write_index``, which every render command calls after writing
its pages: so ``pidm-bench tables`` or ``compare-paper`` run after ``leaderboard`` re-render
the index with their pages linked, and the verdict and leaderboard still on it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

import pidm_bench.render.site.figures as figures
from pidm_bench.data.protocols import get_protocol
from pidm_bench.render.formats import ASSETS, SITE_DATA, HtmlTable, write_index
from pidm_bench.render.grading import TONE, rule_notes
from pidm_bench.render.site.about import about, downloads, write_trials_csv
from pidm_bench.render.site.front import ICONS, LEGEND, caveats, headline
from pidm_bench.render.site.inputs import SiteInputs
from pidm_bench.render.site.leaderboard import TIE_NOTE, summary_table
from pidm_bench.render.site.page import Figure, Figures, Link, Links, Notes, Section, Table, Text, sized
from pidm_bench.render.site.ranks import RankTest, rank_test
from pidm_bench.render.verdict import HEADERS, Claim, evaluate, tally_text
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


def verdict_table(inputs: SiteInputs, claims: list[Claim]) -> tuple[HtmlTable, str]:
    """The verdict of ``pidm_bench.render.verdict``, its columns in the order of
    ``VERDICT_COLUMNS`` (any others after them), and its tally in one sentence; "shown in"
    links the page it names where that page is in the site; each row carries its grade's
    tone (``data-tone``: the colour of its verdict cell)."""
    rows = [c.row() for c in claims]
    headers = [h for h in VERDICT_COLUMNS if h in HEADERS] + [h for h in HEADERS if h not in VERDICT_COLUMNS]
    rows = [[row[HEADERS.index(h)] for h in headers] for row in rows]

    def link(header: str, cell: str) -> str | None:
        page = f"{cell}.html"
        return page if header == "shown in" and cell and (inputs.out_dir / page).is_file() else None

    hrefs = [[link(h, cell) for h, cell in zip(headers, row, strict=True)] for row in rows]
    verdict = headers.index("verdict")
    for row, claim in zip(rows, claims, strict=True):
        if claim.verdict in ICONS:
            row[verdict] = f"{ICONS[claim.verdict]} {row[verdict]}"
    tones = [{"tone": TONE.get(c.verdict, "neutral")} for c in claims]
    return HtmlTable(headers, rows, hrefs=hrefs, row_data=tones, caption="The paper's claims, graded"), (
        f"The verdict's {len(claims)} rows (the paper's claims, what its prior adds, and its claims "
        "asked again where their premises hold), graded: "
        f"{tally_text(claims)}."
    )


def ranks_section(inputs: SiteInputs, test: RankTest | None) -> Section:
    """The critical-difference diagram of the mean ranks, and the tied groups in words."""
    if test is None:
        return Section("ranks", "Which mean ranks differ", [])
    path = figures.critical_difference(
        test.mean_ranks,
        test.groups,
        test.cd,
        inputs.labels,
        figures.method_colors(inputs.methods),
        "Mean ranks and the groups the conditions cannot tell apart",
        inputs.out_dir / "figures" / "critical-difference.svg",
    )
    caption = (
        f"Friedman test over the {test.conditions} conditions (p = {test.friedman_p:.2g}), then the Nemenyi "
        f"post-hoc test at {test.alpha:g}: critical difference CD = {test.cd:.2f} mean ranks. Why: the "
        "conditions are the independent blocks and their RMSEs have no common scale, so only ranks within a "
        "condition compare; Nemenyi tests every pair at once. Methods whose bars overlap, and each black "
        f"line on the right, are statistically tied. With {test.conditions} conditions the test is coarse: "
        "tied means not told apart here, not equal."
    )
    groups = [", ".join(g) for g in test.groups]
    figure = Figure(
        path.relative_to(inputs.out_dir).as_posix(),
        "Critical-difference diagram of the methods' mean ranks over the conditions",
        caption,
    )
    return Section(
        "ranks",
        "Which mean ranks differ",
        [Figures([figure]), Notes([f"Tied group {i + 1}: {g}." for i, g in enumerate(groups)])],
    )


def write_index_page(inputs: SiteInputs, verdict_frame: pd.DataFrame | None = None) -> list[Path]:
    """``site.json`` and the index rendered from it; returns their paths, the per-trial CSV,
    the rank figure's and the shared files'. The verdict reads ``verdict_frame`` (the latest
    records of both suites, as the reproduction report reads them; default the page's own)."""
    out = inputs.out_dir
    data: dict = {"intro": task_paragraph(inputs)}
    written: list[Path] = []
    if not inputs.stats.empty:
        cards = load_cards(out)
        frame = inputs.frame if verdict_frame is None else verdict_frame
        claims = evaluate(frame, inputs.ablation, cards, inputs.samples)
        test = rank_test(inputs.stats)
        verdict, headline_text = verdict_table(inputs, claims)
        data["headline"] = headline(inputs, claims, test)
        data["caveats"] = caveats(cards)
        data["legend"] = [list(m) for m in LEGEND]
        notes = [
            *rule_notes(),
            "The reproduction report sets each of the paper's numbers beside ours "
            "(pidm-bench compare-paper).",
        ]
        ranks = ranks_section(inputs, test)
        written += [out / f.src for b in ranks.blocks if isinstance(b, Figures) for f in b.figures]
        written.append(write_trials_csv(inputs))
        sections = [
            Section(
                "leaderboard",
                "Leaderboard",
                [
                    Table(summary_table(inputs), [TIE_NOTE]),
                    Links([Link("leaderboard.html", "the leaderboard page: notes, cost and ablation")]),
                ],
            ),
            ranks,
            Section(
                "verdict",
                "Verdict: the paper's claims on these trials",
                [Text(headline_text), Table(verdict, notes)],
            ),
            downloads(inputs),
            *about(inputs),
        ]
    else:
        sections = [Section("leaderboard", "Leaderboard", [Text("No results yet.")])]
    data["sections"] = [sized(s.as_dict(), out) for s in sections if s.blocks]
    (out / SITE_DATA).write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return [out / SITE_DATA, *written, write_index(out), *[out / a for a in ASSETS]]

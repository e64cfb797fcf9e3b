"""What the index opens with, above the fold: the headline (the question, who wins without
the truth, where the paper's method ranks and statistically ties, the graded tally of the
paper's claims, each grade with its colour and icon), the caveats that change how every
number reads (test trajectories that are not chaotic, counted from the dynamics cards), and
the legend of the tables' marks.

All of it is derived from the records, the verdict and the cards; nothing is typed in but
the question and the meaning of each mark.
"""

from __future__ import annotations

from pidm_bench.render.formats import PAPER_METHOD
from pidm_bench.render.grading import CATEGORIES, TONE
from pidm_bench.render.leaderboard import DIRTY_MARK, FLOOR_MARK, ORACLE_MARK, SELF_REPORTED_MARK, TIE_MARK
from pidm_bench.render.site.inputs import SiteInputs, slug, split_name
from pidm_bench.render.site.ranks import RankTest
from pidm_bench.render.verdict import CHAOTIC, Claim, tally
from pidm_bench.store.dynamics_card import DynamicsCard
from pidm_bench.systems import SYSTEM_NAMES, get_system

# one icon per grade, distinct within a tone too (colour is never the only cue)
ICONS = {
    CATEGORIES[0]: "✔",  # holds
    CATEGORIES[1]: "✚",  # holds, stronger than published
    CATEGORIES[2]: "◐",  # direction holds, magnitude smaller
    CATEGORIES[3]: "◑",  # direction holds, magnitude larger
    CATEGORIES[4]: "○",  # no detectable effect
    CATEGORIES[5]: "✘",  # contradicted
    CATEGORIES[6]: "⊘",  # premise false
    CATEGORIES[7]: "?",  # untestable here
}
QUESTION = (
    "Can a method rebuild a chaotic system's whole trajectory (and its parameters) from sparse, "
    "noisy observations, and does the paper's method, {paper}, do it better than the alternatives?"
)
# the marks of the tables, what each means (the leaderboard's notes say it at length)
LEGEND = [
    (ORACLE_MARK.strip(), "oracle: given the true parameters (not a fair competitor)"),
    (FLOOR_MARK.strip(), "significantly worse than the interpolation floor (linear-interp or cubic-spline)"),
    (TIE_MARK.strip(), "not told apart from the interpolation floor"),
    ("✗", "trials whose reconstruction diverged (n✗)"),
    (DIRTY_MARK.strip(), "records made from a tree with uncommitted changes"),
    (SELF_REPORTED_MARK.strip(), "self-reported records (a merged submission)"),
    ("bold", "the best value of its column, the oracles left out"),
    ("tinted row", f"{PAPER_METHOD}, the paper's method"),
]  # fmt: skip


def grade(category: str) -> dict[str, str]:
    """How a grade shows: its tone (the colour, ``tone-<tone>`` in site.css) and icon."""
    return {"label": category, "tone": TONE[category], "icon": ICONS[category]}


def headline(inputs: SiteInputs, claims: list[Claim], ranks: RankTest | None) -> dict:
    """The headline as data for ``index.html.j2``: the question, the best method without the
    truth (the best non-oracle by mean rank), the paper's method's place and ties, and the
    claims' tally."""
    ranked = list(inputs.mean_ranks.items())
    fair = [(m, r) for m, r in ranked if inputs.method_data.get(m, {}).get("oracle") != "1"]
    out: dict = {"question": QUESTION.format(paper=PAPER_METHOD), "methods": len(ranked)}
    out["conditions"] = int(inputs.stats.groupby(["system", "split"]).ngroups)
    if fair:
        best, rank = fair[0]
        out["winner"] = {"name": best, "href": f"methods/{slug(best)}.html", "rank": f"{rank:.2f}"}
        out["oracles"] = [m for m, _ in ranked if m not in dict(fair)]
    if PAPER_METHOD in inputs.mean_ranks:
        place = [m for m, _ in ranked].index(PAPER_METHOD) + 1
        tied = ranks.tied_with(PAPER_METHOD) if ranks else []
        out["paper"] = {
            "name": PAPER_METHOD,
            "href": f"methods/{slug(PAPER_METHOD)}.html",
            "place": place,
            "rank": f"{inputs.mean_ranks[PAPER_METHOD]:.2f}",
            "fair_place": [m for m, _ in fair].index(PAPER_METHOD) + 1
            if PAPER_METHOD in dict(fair)
            else None,
            "fair": len(fair),
            "tied": tied,
            "test": "Friedman + Nemenyi" if ranks else "",
        }
    counts = tally(claims)
    out["claims"] = len(claims)
    out["tally"] = [{**grade(c), "n": n} for c, n in counts.items()]
    return out


def caveats(cards: dict[str, DynamicsCard]) -> list[str]:
    """One line per system whose test trajectories are not all chaotic (a positive Lyapunov
    exponent in their own spectrum): how many of each split are periodic, settle on a fixed
    point or are otherwise regular, from the dynamics cards."""
    lines = []
    for system in [s for s in SYSTEM_NAMES if s in cards]:  # in the suite's order
        card = cards[system]
        parts, regular_total, total = [], 0, 0
        for split, entry in card.splits.items():
            counts = dict(entry.label_counts)
            n = sum(counts.values())
            regular = {label: c for label, c in counts.items() if label not in CHAOTIC and c}
            total += n
            regular_total += sum(regular.values())
            if regular:
                shown = ", ".join(f"{c} of {n} {label.replace('_', ' ')}" for label, c in regular.items())
                parts.append(f"{split_name(split)} {shown}")
        if not parts:
            continue
        lead = f"{get_system(system).title}: "
        if card.canonical.n_positive == 0:
            lead += "no positive Lyapunov exponent at the canonical parameters; "
        if regular_total == total:
            lead += f"all {total} test trajectories are regular, none chaotic ({'; '.join(parts)})."
        else:
            lead += f"{regular_total} of {total} test trajectories are not chaotic ({'; '.join(parts)})."
        lines.append(lead)
    return lines

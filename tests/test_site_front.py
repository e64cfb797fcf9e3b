"""The pieces of the site that tell its story, checked without building a site: the method
colours' contrast (WCAG 2.1, at least 3:1 against the figures' white), the icon and colour
of every verdict grade, the Friedman + Nemenyi tie groups, the caveats counted from the
dynamics cards, labels that do not overlap, tables with captions, row headers and the
paper's method marked, and the citation file."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from matplotlib.text import Text

from pidm_bench.render.formats import PAPER_METHOD, HtmlTable, write_table
from pidm_bench.render.grading import CATEGORIES, TONE
from pidm_bench.render.site import figures
from pidm_bench.render.site.front import ICONS, caveats, grade
from pidm_bench.render.site.ranks import nemenyi_cd, rank_test
from pidm_bench.render.verdict import CHAOTIC
from pidm_bench.store.dynamics_card import load_cards
from pidm_bench.systems import SYSTEM_NAMES

REPO = Path(__file__).resolve().parents[1]
CSS = (REPO / "pidm_bench" / "render" / "templates" / "site.css").read_text()


def _luminance(color: str) -> float:
    channels = [int(color.lstrip("#")[i : i + 2], 16) / 255 for i in (0, 2, 4)]
    linear = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in channels]
    return 0.2126 * linear[0] + 0.7152 * linear[1] + 0.0722 * linear[2]


def contrast(a: str, b: str) -> float:
    """The WCAG 2.1 contrast ratio of two sRGB colours."""
    high, low = sorted((_luminance(a), _luminance(b)), reverse=True)
    return (high + 0.05) / (low + 0.05)


def test_contrast_is_the_wcag_ratio() -> None:
    assert contrast("#000000", "#ffffff") == pytest.approx(21.0)
    assert contrast("#777777", "#ffffff") == pytest.approx(4.48, abs=0.01)


def test_every_method_colour_reads_on_the_figures_background() -> None:
    methods = [f"m{i}" for i in range(len(figures.PALETTE))] + [PAPER_METHOD]
    colors = figures.method_colors(methods)
    assert len(set(colors.values())) == len(methods), "one colour per method"
    for method, color in colors.items():
        assert contrast(color, figures.BACKGROUND) >= 3.0, (method, color)
    assert colors[PAPER_METHOD] == figures.PAPER_COLOR and figures.PAPER_COLOR not in figures.PALETTE
    assert figures.emphasised(colors, PAPER_METHOD) and not figures.emphasised(colors, "m0")
    # a method keeps its colour when another joins the board
    assert figures.method_colors(["b", "c"])["b"] == figures.method_colors(["b", "c", "d"])["b"]


def test_every_grade_has_an_icon_and_a_colour() -> None:
    assert set(ICONS) == set(CATEGORIES) and len(set(ICONS.values())) == len(CATEGORIES)
    for category in CATEGORIES:
        shown = grade(category)
        assert shown["tone"] == TONE[category]
        assert f".tone-{shown['tone']}" in CSS, f"site.css has no colour for the tone {shown['tone']}"


def _stats(ranks: np.ndarray) -> pd.DataFrame:
    """A statistics frame of per-condition ranks (conditions x methods)."""
    n, k = ranks.shape
    return pd.DataFrame(
        [
            {"system": f"s{i // 2}", "split": ("id", "ood")[i % 2], "method": f"m{j}", "rank": ranks[i, j]}
            for i in range(n)
            for j in range(k)
        ]
    )


def test_nemenyi_critical_difference_matches_demsar() -> None:
    # Demšar (2006), table 5: q_0.05 = 2.728 for five classifiers, 3.164 for ten
    assert nemenyi_cd(5, 10) == pytest.approx(2.728 * np.sqrt(5 * 6 / 60), rel=2e-3)
    assert nemenyi_cd(10, 10) == pytest.approx(3.164 * np.sqrt(10 * 11 / 60), rel=2e-3)


def test_rank_test_ties_what_ten_conditions_cannot_tell_apart() -> None:
    # m0 and m1 swap first and second place; m2..m5 always in their order, far behind
    ranks = np.array([[1 + (i % 2), 2 - (i % 2), 3, 4, 5, 6] for i in range(10)], dtype=float)
    test = rank_test(_stats(ranks))
    assert test is not None and test.friedman_p < 1e-6
    assert test.mean_ranks["m0"] == pytest.approx(1.5) and list(test.mean_ranks)[-1] == "m5"
    assert "m1" in test.tied_with("m0") and "m5" not in test.tied_with("m0")
    for group in test.groups:  # every pair in a group lies within the CD
        spread = test.mean_ranks[group[-1]] - test.mean_ranks[group[0]]
        assert spread <= test.cd
    # ranks that never differ: the Friedman test finds nothing, all one tie
    shuffled = np.array([np.roll(np.arange(1, 7), i) for i in range(12)], dtype=float)
    flat = rank_test(_stats(shuffled[:10]))
    assert flat is not None and flat.friedman_p > 0.05 and flat.groups == [list(flat.mean_ranks)]
    assert rank_test(_stats(ranks[:, :2])) is None  # two methods: nothing to test


def test_caveats_count_the_regular_trajectories_of_the_cards() -> None:
    cards = load_cards(REPO / "leaderboard")
    if not cards:
        pytest.skip("no dynamics cards in leaderboard/")
    lines = caveats(cards)
    for system, card in cards.items():
        if system not in SYSTEM_NAMES:  # the caveats are the paper's suite's; the premise systems have pages
            assert not [line for line in lines if line.startswith(figures_title(system) + ":")]
            continue
        regular = {
            split: {k: v for k, v in dict(e.label_counts).items() if k not in CHAOTIC and v}
            for split, e in card.splits.items()
        }
        mine = [line for line in lines if line.startswith(figures_title(system) + ":")]
        if not any(regular.values()):
            assert not mine
            continue
        assert len(mine) == 1
        for split, counts in regular.items():
            n = sum(dict(card.splits[split].label_counts).values())
            for label, count in counts.items():
                assert f"{count} of {n} {label.replace('_', ' ')}" in mine[0]


def figures_title(system: str) -> str:
    from pidm_bench.systems import get_system

    return get_system(system).title


def test_point_labels_do_not_overlap() -> None:
    plt = figures.pyplot()
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.scatter([1.0, 1.01, 5.0], [5.7, 5.9, 2.0])
    figures._labels(
        ax, [(1.0, 5.7, "pidm-dp", True), (1.01, 5.9, "pure-ai", False), (5.0, 2.0, "enks", False)]
    )
    fig.canvas.draw()
    boxes = [Text.get_window_extent(t) for t in ax.texts]  # the text itself, not its leader line
    assert len(boxes) == 3
    for i in range(3):
        for j in range(i + 1, 3):
            assert not boxes[i].overlaps(boxes[j]), (ax.texts[i].get_text(), ax.texts[j].get_text())
    assert ax.texts[[t.get_text() for t in ax.texts].index("pidm-dp")].get_fontweight() == "bold"
    plt.close(fig)


class _Table(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag: str, attrs: list) -> None:
        self.tags.append((tag, dict(attrs)))


def test_tables_have_captions_row_headers_and_the_paper_marked(tmp_path: Path) -> None:
    table = HtmlTable(
        ["method", "rmse"],
        [[f"{PAPER_METHOD} †", "1.0"], ["other", "2.0"]],
        marked=PAPER_METHOD,
        row_data=[{"oracle": "1"}, {"oracle": "0"}],
    )
    cells = table.as_dict()
    assert [r["marked"] for r in cells["rows"]] == [True, False]
    assert HtmlTable(["method"], [[PAPER_METHOD]]).as_dict()["rows"][0]["marked"] is False  # only when asked
    write_table(tmp_path, "t", "A title", ["method", "rmse"], [[PAPER_METHOD, "1"], ["b", "2"]])
    parser = _Table()
    text = (tmp_path / "t.html").read_text()
    parser.feed(text)
    assert re.search(r"<caption>A title</caption>", text)
    # a document written before the site exists (no site.json yet) marks the paper's row too
    assert not (tmp_path / "site.json").exists()
    assert re.search(r'<tr class="paper"[^>]*><th scope="row" class="paper">' + PAPER_METHOD, text)
    assert [a.get("scope") for t, a in parser.tags if t == "th"] == ["col", "col", "row", "row"]
    regions = [a["aria-label"] for t, a in parser.tags if a.get("role") == "region"]
    assert regions == ["A title"]


def test_the_citation_file_is_cff_1_2_0() -> None:
    cff = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0"
    assert {"message", "title", "authors"} <= set(cff), "the keys CFF 1.2.0 requires"
    assert all("name" in a or "family-names" in a for a in cff["authors"])
    assert re.fullmatch(r"\d+\.\d+\.\d+", str(cff["version"]))
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert cff["version"] == project["version"], "the citation names the package's version"


def test_an_oracle_is_never_the_best_in_bold() -> None:
    table = HtmlTable(
        ["method", "rmse"],
        [["enks †", "0.5"], ["a", "1.0"], ["b", "2.0"]],
        {"rmse": "min"},
        row_data=[{"oracle": "1"}, {"oracle": "0"}, {"oracle": "0"}],
    )
    assert [row[1].bold for row in table.cells()] == [False, True, False]
    assert HtmlTable(["m", "rmse"], [["o", "0.5"], ["a", "1.0"]], {"rmse": "min"}).cells()[0][1].bold


def test_a_run_that_left_the_tuned_configuration_says_so(tmp_path: Path) -> None:
    from pidm_bench.render.site.inputs import TuningStudy
    from pidm_bench.render.site.method import run_differs

    study = TuningStudy(
        "lorenz96", tmp_path / "s.json", 4, {}, True, "trial 1", 3.2, {"lr": 0.0088037, "epochs": 12}
    )

    def record(system: str, **config: object) -> dict:
        return {"system": system, "provenance": {"config": config}}

    assert run_differs(study, [record("lorenz96", lr=0.0088, epochs=12)]) == "as tuned"  # rounded alike
    said = run_differs(
        study, [record("lorenz63", lr=1.0, epochs=1), record("lorenz96", lr=0.0088, epochs=15)]
    )
    assert said == "differs: epochs 12 tuned, 15 run"
    assert run_differs(study, []) == "—"


def test_a_column_that_never_varies_moves_into_the_caption() -> None:
    from pidm_bench.render.site.leaderboard import without_steady

    headers = ["method", "rmse", "failed", "diverged", "n"]
    rows = [["a", "1.0", "0/60", "0/60", "30"], ["b", "2.0", "0/60", "3/60", "30"]]
    kept, left, said = without_steady(headers, rows)
    assert kept == ["method", "rmse", "diverged"] and left == [["a", "1.0", "0/60"], ["b", "2.0", "3/60"]]
    assert said == "; every method: failed 0/60, n 30"
    assert without_steady(["method", "rmse"], [["a", "1"], ["b", "1"]]) == (
        ["method", "rmse"],
        [["a", "1"], ["b", "1"]],
        "",
    )  # only the bookkeeping columns: a score that ties is news


def test_the_records_are_linked_where_they_lie_inside_the_site(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from pidm_bench.render.site.about import records_links

    folder = tmp_path / "results" / "cpu" / "pidm-dp"
    folder.mkdir(parents=True)
    for name in ("lorenz63-id.jsonl", "lorenz63-id@obs2-noise01.jsonl", "rossler-ood.jsonl"):
        (folder / name).write_text("{}\n")
    inside = SimpleNamespace(results_dir=tmp_path / "results", profile="cpu", out_dir=tmp_path)
    links = records_links(inside, "pidm-dp")
    assert [link.href for link in links] == [
        "results/cpu/pidm-dp/lorenz63-id.jsonl",
        "results/cpu/pidm-dp/rossler-ood.jsonl",
    ], "the grid's files are the grid page's"
    outside = SimpleNamespace(results_dir=tmp_path / "results", profile="cpu", out_dir=tmp_path / "site")
    assert records_links(outside, "pidm-dp") == []  # a link would leave the site

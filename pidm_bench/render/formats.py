"""Writing tables three ways: Markdown, LaTeX (booktabs) and a static HTML page; one table
(``write_table``) or a document of several (``write_document``); and the HTML pieces every
page of the static site shares: the page layout (``templates/base.html.j2``, one stylesheet
and one script, ``site.css`` and ``site.js``, at the site's root, and the bar of ``NAV`` on
top of every page, renewed by ``write_index`` as pages are added), ``HtmlTable`` (sortable
and filterable, a caption and row headers, the best value of chosen columns in bold, the
paper's method marked) and ``write_index``. A document's tables link the method, system and
page names the site has pages for.

The best value of a column is found here, when the page is rendered, not in the browser: a
page reads the same with scripts off, and the rule is testable in Python. ``cell_number``
reads a cell the way ``site.js`` sorts it (the number a cell starts with).
"""

from __future__ import annotations

import html
import json
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

from jinja2 import Environment, PackageLoader, select_autoescape
from tabulate import tabulate

from pidm_bench.render.latex import escape, latex_table

_ENV = Environment(
    loader=PackageLoader("pidm_bench.render", "templates"), autoescape=select_autoescape(["html", "j2"])
)
MISSING = "—"
# The site's shared files, at its root, and the folders its pages live in (one level deep).
ASSETS = ("site.css", "site.js")
SUBFOLDERS = ("tables", "systems", "methods", "dynamics")
# What the site's index shows beyond its links (written by pidm_bench.render.site).
SITE_DATA = "site.json"
# the paper's method: its rows are marked in every table, and the verdict's budget check puts
# its published numbers in place of ours
PAPER_METHOD = "pidm-dp"
_NUMBER = re.compile(r"^[\s\[(]*(?:p\s*)?[<≤=~]?\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")
# What turns a cell's text into Markdown rather than text: a cell separator, emphasis,
# code, strikethrough, an entity, an HTML tag or a link. "p<0.001", a footnote "[a]" and the
# underscore inside "rabinovich_fabrikant" are text already, and are left as they are.
_MARKDOWN = re.compile(r"[\\|*`~&]|<(?=[A-Za-z/!?])|(?<![0-9A-Za-z])_|_(?![0-9A-Za-z])|\](?=[(\[:])")
_NAV_BAR = re.compile(r"<!-- nav -->.*?<!-- /nav -->", re.S)
_TITLE = re.compile(r"<title>(.*?)(?: · pidm-bench)?</title>", re.S)
# Groups of the index's list of pages: the site's folders, then the top-level reports in order.
_GROUPS = {
    "": "Reports",
    "systems": "Systems",
    "dynamics": "Dynamics cards",
    "methods": "Methods",
    "tables": "The paper's tables",
}
_FIRST = ("leaderboard.html", "leaderboard_conditions.html", "leaderboard_cost.html", "reproduction.html")
# The bar on top of every page: the pages a reader goes to, then every page (the index's list,
# which links each system, method and dynamics card). A page not written yet is left out of it.
NAV = (
    ("index.html", "Home"),
    ("leaderboard.html", "Leaderboard"),
    ("leaderboard_conditions.html", "By condition"),
    ("leaderboard_crps.html", "Uncertainty (CRPS)"),
    ("posterior_reference.html", "Posterior distance"),
    ("leaderboard_cost.html", "Cost"),
    ("leaderboard_premise.html", "Premises true"),
    ("reproduction.html", "Paper vs ours"),
    ("grid.html", "Observation grid"),
    ("index.html#pages", "Every page"),
)


def fmt(value: Any, digits: int = 4) -> str:
    """A number for a table cell; missing values are shown as such."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return MISSING
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def p_text(p: float) -> str:
    """A p-value as printed: never a bare 0 or 1."""
    if not math.isfinite(p):
        return MISSING
    return "< 0.001" if p < 0.001 else "> 0.999" if p > 0.999 else f"{p:.3f}"


def mean_std(mean: float, std: float, digits: int = 4) -> str:
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return MISSING
    if std is None or (isinstance(std, float) and math.isnan(std)):
        return fmt(mean, digits)
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def markdown_table(rows: list[list[Any]], headers: list[str]) -> str:
    """A GitHub-flavoured Markdown table whose cells read as the text they hold: a name
    such as ``a|b``, ``*x*`` or ``<b>`` is escaped, not a column break, emphasis or a tag."""

    def cell(value: Any) -> Any:
        if not isinstance(value, str):
            return value
        return _MARKDOWN.sub(lambda m: "\\" + m.group(0), " ".join(value.splitlines()))

    cells = [[cell(value) for value in row] for row in rows]
    return tabulate(cells, headers=[cell(h) for h in headers], tablefmt="github")


def cell_number(text: str) -> float | None:
    """The number a table cell stands for, as ``site.js`` sorts it: the number it starts
    with ("1.23 ± 0.4" and "1.23 (2 failed)": 1.23, "[0.1, 0.2]": 0.1, "p<0.001": 0.001,
    "3/60": 3), 1 for "n.s." (a p-value above every significant one), None for a missing
    value or text."""
    text = text.strip()
    if text.startswith("n.s."):
        return 1.0
    match = _NUMBER.match(text)
    return float(match.group(1)) if match else None


@dataclass
class Cell:
    """One rendered cell: its text, a link relative to the site's root, whether it is the
    best of its column, and whether it names the marked method (the paper's)."""

    text: str
    href: str | None = None
    bold: bool = False
    marked: bool = False


@dataclass
class HtmlTable:
    """An HTML table, sortable by any column unless ``sortable`` is false (a card of
    fields and values). ``best`` maps a header to "min" or "max": the cells of that column
    holding its best number are bold (ties all bold; none where the column has fewer than
    two distinct numbers, or where more than half its rows hold the best: nothing stands
    out); a row whose ``row_data`` marks an oracle is never bold. ``hrefs``, parallel to
    ``rows``, links cells (paths relative to the site's root, None: no link). ``marked``
    names a method (the paper's): a cell naming it (its first word) is marked, and so is a
    row it heads. ``row_data`` (parallel to ``rows``) and ``column_data`` (by header) are
    ``data-*`` attributes of rows and columns, what the page's filters (``site.js``) read:
    ``oracle``, ``learned``, ``system``, ``split``."""

    headers: list[str]
    rows: list[list[str]]
    best: dict[str, str] = field(default_factory=dict)
    hrefs: list[list[str | None]] | None = None
    caption: str = ""
    sortable: bool = True
    marked: str = ""
    row_data: list[dict[str, str]] | None = None
    column_data: dict[str, dict[str, str]] = field(default_factory=dict)

    def cells(self) -> list[list[Cell]]:
        winners = {}
        # the best of the fair competitors: an oracle (given the truth) is never the one in bold
        fair = {
            i for i in range(len(self.rows)) if not self.row_data or self.row_data[i].get("oracle") != "1"
        }
        for header, how in self.best.items():
            column = self.headers.index(header)
            numbers = [n for i in sorted(fair) if (n := cell_number(self.rows[i][column])) is not None]
            if len(set(numbers)) > 1:
                best = min(numbers) if how == "min" else max(numbers)
                if 2 * numbers.count(best) <= len(numbers):  # most rows sharing it: nothing stands out
                    winners[column] = best
        return [
            [
                Cell(
                    text,
                    self.hrefs[i][j] if self.hrefs else None,
                    j in winners and cell_number(text) == winners[j] and i in fair,
                    bool(self.marked) and text.split(" ", 1)[0] == self.marked,
                )
                for j, text in enumerate(row)
            ]
            for i, row in enumerate(self.rows)
        ]

    def as_dict(self) -> dict[str, Any]:
        """What the templates (and the site's ``site.json``) take."""
        cells = self.cells()
        return {
            "caption": self.caption,
            "sortable": self.sortable,
            "headers": self.headers,
            "columns": [self.column_data.get(h, {}) for h in self.headers],
            "rows": [
                {"marked": bool(row) and row[0].marked, "data": self.row_data[i] if self.row_data else {}}
                for i, row in enumerate(cells)
            ],
            "cells": [[asdict(c) for c in row] for row in cells],
        }


def render_page(path: Path, site_root: Path, template: str, **context: Any) -> Path:
    """Render ``template`` to ``path``, a page of the site rooted at ``site_root``: its links
    to the index, the stylesheet and the script are relative, so the site opens from disk."""
    rel = path.relative_to(site_root)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = _ENV.get_template(template).render(root=_root(rel), nav=_nav(rel, site_root), **context)
    path.write_text(text, encoding="utf-8")
    return path


def _root(rel: Path) -> str:
    return "../" * (len(rel.parts) - 1)


def _nav(rel: Path, site_root: Path) -> list[dict[str, Any]]:
    """The bar's links from the page ``rel``: those of ``NAV`` whose page is written (the
    index always: it is written last)."""
    return [
        {"href": href, "text": text, "current": href == rel.as_posix()}
        for href, text in NAV
        if "#" in href or href in (rel.as_posix(), "index.html") or (site_root / href).is_file()
    ]


def _renew_nav(site_root: Path, rel: Path) -> None:
    """The bar of a page written earlier, brought up to the pages written since (each render
    command writes some; the bar of every page then links all of them)."""
    path = site_root / rel
    text = path.read_text(encoding="utf-8")
    bar = _ENV.get_template("nav.html.j2").render(root=_root(rel), nav=_nav(rel, site_root)).strip()
    renewed = _NAV_BAR.sub(lambda _: bar, text, count=1)
    if renewed != text:
        path.write_text(renewed, encoding="utf-8")


def _site_root(out_dir: Path) -> Path:
    """The root of the site a page written into ``out_dir`` belongs to: the folder itself,
    or its parent for the site's subfolders (``pidm-bench tables`` writes into tables/)."""
    return out_dir.parent if out_dir.name in SUBFOLDERS else out_dir


_NAME = re.compile(r"^[A-Za-z0-9._-]+$")


def _linked_table(site_root: Path, headers: list[str], rows: list[list[str]]) -> HtmlTable:
    """A document's table whose method, system and page names link their pages where the site
    has them (a cell whose first word names one: "pidm-dp", "enks †", "lorenz63",
    "leaderboard_conditions"), and whose rows of the paper's method (:data:`PAPER_METHOD`)
    are marked."""
    hrefs = []
    for row in rows:
        links = []
        for text in row:
            first = str(text).split(" ", 1)[0]
            found = [f"{folder}{first}.html" for folder in ("methods/", "systems/", "") if _NAME.match(first)]
            links.append(next((h for h in found if (site_root / h).is_file()), None))
        hrefs.append(links)
    return HtmlTable(headers, rows, hrefs=hrefs, marked=PAPER_METHOD)


_LENGTH = re.compile(r"^\s*([0-9.]+)\s*(pt|px)?\s*$")


def svg_size(path: Path) -> tuple[int, int]:
    """The width and height of an SVG in CSS pixels (matplotlib writes points: 1 pt = 4/3 px);
    (0, 0) where the file or its size cannot be read."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return 0, 0
    size = []
    for attr in ("width", "height"):
        match = _LENGTH.match(root.get(attr, ""))
        if not match:
            return 0, 0
        size.append(round(float(match.group(1)) * (4 / 3 if match.group(2) == "pt" else 1)))
    return size[0], size[1]


@dataclass
class Section:
    """One part of a rendered document: a heading, an optional paragraph, an optional figure
    (an SVG path relative to the document, shown in the Markdown and HTML; LaTeX has no SVG),
    a table and its notes. ``key`` names it in labels and anchors."""

    key: str
    title: str
    headers: list[str]
    rows: list[list[str]]
    notes: list[str] = field(default_factory=list)
    intro: str = ""
    figure: str = ""


def write_document(
    out_dir: Path, stem: str, title: str, sections: list[Section], notes: list[str] | None = None
) -> list[Path]:
    """``stem``.md, .tex and .html holding every section in order (one ``table`` float per
    section in the LaTeX, labelled ``tab:stem-key``) and the document's notes at the end."""
    out_dir.mkdir(parents=True, exist_ok=True)
    notes = notes or []
    md = [f"# {title}\n"]
    tex = [f"% {title}"]
    for s in sections:
        md.append(f"## {s.title}\n")
        if s.intro:
            md.append(s.intro + "\n")
            tex.append(escape(s.intro) + "\n")
        if s.figure:
            md.append(f"![{s.title}]({s.figure})\n")
        md.append(markdown_table(s.rows, s.headers) + "\n")
        if s.notes:
            md.append("\n".join(f"- {n}" for n in s.notes) + "\n")
        tex.append(latex_table(f"{stem}-{s.key}", s.title, s.headers, s.rows, s.notes))
    if notes:
        md.append("## Notes\n\n" + "\n".join(f"- {n}" for n in notes) + "\n")
        tex.append("\n".join(escape(n) + r"\par" for n in notes))
    paths = [out_dir / f"{stem}.md", out_dir / f"{stem}.tex"]
    for path, text in zip(paths, ("\n".join(md), "\n".join(tex) + "\n"), strict=True):
        path.write_text(text, encoding="utf-8")
    root = _site_root(out_dir)
    shown = [
        {
            **asdict(s),
            "table": _linked_table(root, s.headers, s.rows).as_dict(),
            "size": svg_size(out_dir / s.figure) if s.figure else (0, 0),
        }
        for s in sections
    ]
    page = out_dir / f"{stem}.html"
    return [
        *paths,
        render_page(page, _site_root(out_dir), "document.html.j2", title=title, sections=shown, notes=notes),
    ]


def write_table(
    out_dir: Path,
    stem: str,
    title: str,
    headers: list[str],
    rows: list[list[str]],
    notes: list[str] | None = None,
    *,
    html: bool = True,
) -> list[Path]:
    """``stem``.md, ``stem``.tex and (unless ``html`` is false: the site renders that page
    itself) ``stem``.html under ``out_dir``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    notes = notes or []
    md = f"# {title}\n\n" + markdown_table(rows, headers) + "\n"
    if notes:
        md += "\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    tex = latex_table(stem, title, headers, rows, notes)
    paths = [out_dir / f"{stem}.md", out_dir / f"{stem}.tex"]
    for path, text in zip(paths, (md, tex), strict=True):
        path.write_text(text, encoding="utf-8")
    if html:
        table = _linked_table(_site_root(out_dir), headers, rows).as_dict()
        page = out_dir / f"{stem}.html"
        paths.append(
            render_page(page, _site_root(out_dir), "table.html.j2", title=title, table=table, notes=notes)
        )
    return paths


def write_index(out_dir: Path) -> Path:
    """``index.html`` of the site under ``out_dir``: the headline, what the task is, its
    caveats and marks, the verdict and the summary leaderboard (what the site left in
    ``site.json``, when it was rendered),
    then a link to every page under ``out_dir``, titled as the page is; and the stylesheet and
    script every page loads. Every render command calls it, so pages written later (the
    paper's tables, the reproduction report) are linked too, from the index and from the bar
    on top of every page (renewed here)."""
    out_dir = Path(out_dir)
    data_path = out_dir / SITE_DATA
    data = json.loads(data_path.read_text(encoding="utf-8")) if data_path.is_file() else {}
    groups: dict[str, list[dict[str, str]]] = {}
    pages = [p.relative_to(out_dir) for p in out_dir.rglob("*.html")]
    for rel in pages:
        _renew_nav(out_dir, rel)
    for rel in sorted(
        (p for p in pages if len(p.parts) <= 2 and p.as_posix() != "index.html"), key=_page_key
    ):
        folder = rel.parts[0] if len(rel.parts) == 2 else ""
        title = _TITLE.search((out_dir / rel).read_text(encoding="utf-8"))
        text = html.unescape(title.group(1).strip()) if title else rel.stem
        groups.setdefault(_GROUPS.get(folder, folder), []).append({"href": rel.as_posix(), "text": text})
    for asset in ASSETS:
        (out_dir / asset).write_text(files("pidm_bench.render").joinpath("templates", asset).read_text())
    return render_page(
        out_dir / "index.html",
        out_dir,
        "index.html.j2",
        title="pidm-bench",
        intro=data.get(
            "intro",
            "Reconstructing chaotic trajectories and identifying their parameters from "
            "sparse, noisy observations.",
        ),
        contents=data.get("sections", []),
        headline=data.get("headline"),
        caveats=data.get("caveats", []),
        legend=data.get("legend", []),
        groups=list(groups.items()),
    )


def _page_key(rel: Path) -> tuple:
    """The index's order: the site's folders as in ``_GROUPS``, others after them; within
    the top level the reports of ``_FIRST`` first."""
    folder = rel.parts[0] if len(rel.parts) == 2 else ""
    rank = list(_GROUPS).index(folder) if folder in _GROUPS else len(_GROUPS)
    return (rank, folder, _FIRST.index(rel.name) if rel.name in _FIRST else len(_FIRST), rel.as_posix())

"""Writing tables three ways: Markdown, LaTeX (booktabs) and a static HTML page; one table
(``write_table``) or a document of several (``write_document``); and the HTML pieces every
page of the static site shares: the page layout (``templates/base.html.j2``, one stylesheet
and one script, ``site.css`` and ``site.js``, at the site's root), ``HtmlTable`` (sortable,
the best value of chosen columns in bold) and ``write_index``.

The best value of a column is found here, when the page is rendered, not in the browser: a
page reads the same with scripts off, and the rule is testable in Python. ``cell_number``
reads a cell the way ``site.js`` sorts it (the number a cell starts with).
"""

from __future__ import annotations

import html
import json
import math
import re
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
SUBFOLDERS = ("tables", "systems", "methods")
# What the site's index shows beyond its links (written by pidm_bench.render.site).
SITE_DATA = "site.json"
_NUMBER = re.compile(r"^[\s\[(]*(?:p\s*)?[<≤=~]?\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")
# What turns a cell's text into Markdown rather than text: a cell separator, emphasis,
# code, strikethrough, an entity, an HTML tag or a link. "p<0.001", a footnote "[a]" and the
# underscore inside "rabinovich_fabrikant" are text already, and are left as they are.
_MARKDOWN = re.compile(r"[\\|*`~&]|<(?=[A-Za-z/!?])|(?<![0-9A-Za-z])_|_(?![0-9A-Za-z])|\](?=[(\[:])")
_TITLE = re.compile(r"<title>(.*?)(?: · pidm-bench)?</title>", re.S)
# Groups of the index's list of pages: the site's folders, then the top-level reports in order.
_GROUPS = {"": "Reports", "systems": "Systems", "methods": "Methods", "tables": "The paper's tables"}
_FIRST = ("leaderboard.html", "leaderboard_conditions.html", "leaderboard_cost.html", "reproduction.html")


def fmt(value: Any, digits: int = 4) -> str:
    """A number for a table cell; missing values are shown as such."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return MISSING
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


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
    """One rendered cell: its text, a link relative to the site's root, and whether it is
    the best of its column."""

    text: str
    href: str | None = None
    bold: bool = False


@dataclass
class HtmlTable:
    """An HTML table, sortable by any column unless ``sortable`` is false (a card of
    fields and values). ``best`` maps a header to "min" or "max": the cells of that column
    holding its best number are bold (ties all bold; none where the column has fewer than
    two distinct numbers, or where more than half its rows hold the best: nothing stands
    out). ``hrefs``, parallel to ``rows``, links cells (paths relative to the site's root,
    None: no link)."""

    headers: list[str]
    rows: list[list[str]]
    best: dict[str, str] = field(default_factory=dict)
    hrefs: list[list[str | None]] | None = None
    caption: str = ""
    sortable: bool = True

    def cells(self) -> list[list[Cell]]:
        winners = {}
        for header, how in self.best.items():
            column = self.headers.index(header)
            numbers = [n for row in self.rows if (n := cell_number(row[column])) is not None]
            if len(set(numbers)) > 1:
                best = min(numbers) if how == "min" else max(numbers)
                if 2 * numbers.count(best) <= len(numbers):  # most rows sharing it: nothing stands out
                    winners[column] = best
        return [
            [
                Cell(
                    text,
                    self.hrefs[i][j] if self.hrefs else None,
                    j in winners and cell_number(text) == winners[j],
                )
                for j, text in enumerate(row)
            ]
            for i, row in enumerate(self.rows)
        ]

    def as_dict(self) -> dict[str, Any]:
        """What the templates (and the site's ``site.json``) take."""
        return {
            "caption": self.caption,
            "sortable": self.sortable,
            "headers": self.headers,
            "cells": [[asdict(c) for c in row] for row in self.cells()],
        }


def render_page(path: Path, site_root: Path, template: str, **context: Any) -> Path:
    """Render ``template`` to ``path``, a page of the site rooted at ``site_root``: its links
    to the index, the stylesheet and the script are relative, so the site opens from disk."""
    depth = len(path.relative_to(site_root).parts) - 1
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_ENV.get_template(template).render(root="../" * depth, **context), encoding="utf-8")
    return path


def _site_root(out_dir: Path) -> Path:
    """The root of the site a page written into ``out_dir`` belongs to: the folder itself,
    or its parent for the site's subfolders (``pidm-bench tables`` writes into tables/)."""
    return out_dir.parent if out_dir.name in SUBFOLDERS else out_dir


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
    shown = [{**asdict(s), "table": HtmlTable(s.headers, s.rows).as_dict()} for s in sections]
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
        table = HtmlTable(headers, rows).as_dict()
        page = out_dir / f"{stem}.html"
        paths.append(
            render_page(page, _site_root(out_dir), "table.html.j2", title=title, table=table, notes=notes)
        )
    return paths


def write_index(out_dir: Path) -> Path:
    """``index.html`` of the site under ``out_dir``: what the task is, the verdict and the
    summary leaderboard (the sections the site left in ``site.json``, when it was rendered),
    then a link to every page under ``out_dir``, titled as the page is; and the stylesheet and
    script every page loads. Every render command calls it, so pages written later (the
    paper's tables, the reproduction report) are linked too."""
    out_dir = Path(out_dir)
    data_path = out_dir / SITE_DATA
    data = json.loads(data_path.read_text(encoding="utf-8")) if data_path.is_file() else {}
    groups: dict[str, list[dict[str, str]]] = {}
    pages = [p.relative_to(out_dir) for p in out_dir.rglob("*.html")]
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
        groups=list(groups.items()),
    )


def _page_key(rel: Path) -> tuple:
    """The index's order: the site's folders as in ``_GROUPS``, others after them; within
    the top level the reports of ``_FIRST`` first."""
    folder = rel.parts[0] if len(rel.parts) == 2 else ""
    rank = list(_GROUPS).index(folder) if folder in _GROUPS else len(_GROUPS)
    return (rank, folder, _FIRST.index(rel.name) if rel.name in _FIRST else len(_FIRST), rel.as_posix())

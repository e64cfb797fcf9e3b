"""Writing one table three ways: Markdown, LaTeX (booktabs) and a static HTML page."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from jinja2 import Environment, PackageLoader, select_autoescape
from tabulate import tabulate

from pidm_bench.render.latex import latex_table

_ENV = Environment(
    loader=PackageLoader("pidm_bench.render", "templates"), autoescape=select_autoescape(["html"])
)
MISSING = "—"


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


def write_table(
    out_dir: Path,
    stem: str,
    title: str,
    headers: list[str],
    rows: list[list[str]],
    notes: list[str] | None = None,
    images: list[str] | None = None,
) -> list[Path]:
    """``stem``.md, ``stem``.tex and ``stem``.html under ``out_dir``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    notes = notes or []
    md = f"# {title}\n\n" + tabulate(rows, headers=headers, tablefmt="github") + "\n"
    if notes:
        md += "\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    tex = latex_table(stem, title, headers, rows, notes)
    html = _ENV.get_template("table.html.j2").render(
        title=title, headers=headers, rows=rows, notes=notes, images=images or []
    )
    paths = [out_dir / f"{stem}.md", out_dir / f"{stem}.tex", out_dir / f"{stem}.html"]
    for path, text in zip(paths, (md, tex, html), strict=True):
        path.write_text(text, encoding="utf-8")
    return paths


def write_index(out_dir: Path) -> Path:
    """``index.html``: links to every rendered page under ``out_dir`` (the static site)."""
    pages = sorted(
        p.relative_to(out_dir).as_posix() for p in out_dir.rglob("*.html") if p.name != "index.html"
    )
    html = _ENV.get_template("index.html.j2").render(pages=pages)
    path = out_dir / "index.html"
    path.write_text(html, encoding="utf-8")
    return path

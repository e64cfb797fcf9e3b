"""A page of the site as data: sections of blocks (a paragraph, a table, figures,
preformatted text, links, notes), rendered by one template (``templates/page.html.j2``,
with the blocks' markup in ``macros.html.j2``, which the index uses too).

Pages are built as plain data rather than one template per page kind so that each page
module says what its page holds in Python, where it is tested, and the index can keep its
sections as JSON (``site.json``) for ``write_index`` to render again after other commands.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pidm_bench.render.formats import HtmlTable, render_page, svg_size


@dataclass
class Text:
    text: str
    kind: str = "text"


@dataclass
class Table:
    table: HtmlTable
    notes: list[str] = field(default_factory=list)
    kind: str = "table"

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "table": self.table.as_dict(), "notes": self.notes}


@dataclass
class Figure:
    """An image: ``src`` relative to the site's root; its size in CSS pixels (0: unknown),
    filled from the SVG by ``sized`` so that the page reserves its place before it loads."""

    src: str
    alt: str
    caption: str
    width: int = 0
    height: int = 0


def sized(section: dict[str, Any], site_root: Path) -> dict[str, Any]:
    """A section (``Section.as_dict``) whose figures carry their size."""
    for block in section["blocks"]:
        for f in block.get("figures", []) if block["kind"] == "figures" else []:
            f["width"], f["height"] = svg_size(site_root / f["src"])
    return section


@dataclass
class Figures:
    figures: list[Figure]
    kind: str = "figures"


@dataclass
class Pre:
    text: str
    kind: str = "pre"


@dataclass
class Link:
    """A link: ``href`` relative to the site's root."""

    href: str
    text: str
    note: str = ""


@dataclass
class Links:
    links: list[Link]
    kind: str = "links"


@dataclass
class Notes:
    lines: list[str]
    kind: str = "notes"


Block = Text | Table | Figures | Pre | Links | Notes


@dataclass
class Section:
    """A titled part of a page; ``key`` is its anchor."""

    key: str
    title: str
    blocks: list[Block]

    def as_dict(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "title": self.title,
            "blocks": [b.as_dict() if isinstance(b, Table) else asdict(b) for b in self.blocks],
        }


def write_page(
    site_root: Path,
    rel: str,
    title: str,
    sections: list[Section],
    intro: str = "",
    crumbs: list[Link] | None = None,
) -> Path:
    """Write the page ``rel`` (a path relative to ``site_root``) with its sections; a table
    of contents when it has more than two."""
    return render_page(
        site_root / rel,
        site_root,
        "page.html.j2",
        title=title,
        intro=intro,
        contents=[sized(s.as_dict(), site_root) for s in sections if s.blocks],
        crumbs=[asdict(c) for c in crumbs or []],
    )

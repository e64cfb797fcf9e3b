"""One table as LaTeX: a booktabs ``table`` float with a caption, a label and notes, that
compiles with pdflatex in any document loading the packages in :data:`PACKAGES`.

Every cell is escaped and every non-ASCII mark is mapped to a LaTeX command through
:data:`UNICODE_TO_LATEX`; a character with no mapping raises :class:`LatexEncodingError`
instead of reaching a file that pdflatex rejects (or prints without the glyph).

Wide tables are shrunk to the line width with graphicx's ``\\resizebox``, and only when
they are wider than the line, so narrow tables keep their natural size. That was chosen
over ``table*`` (which only widens a float in two-column documents and still overflows a
12-column table) and over ``\\small`` alone (too little for the leaderboard); columns
holding prose are wrapped first, so shrinking does not make them unreadably small.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Sequence

# The preamble packages the written tables need: booktabs for the rules, graphicx for \resizebox.
PACKAGES = ("booktabs", "graphicx", "longtable", "array", "pdflscape")

# LaTeX's special characters, plus those the default OT1 font encoding prints as other glyphs.
_SPECIAL = {
    "\\": r"\textbackslash{}",
    "{": r"\{",
    "}": r"\}",
    "$": r"$\$$",  # the math dollar: text mode \$ also comes from the TS1 font (see the daggers below)
    "&": r"\&",
    "#": r"\#",
    "%": r"\%",
    "_": r"\_",
    "^": r"\textasciicircum{}",
    # In this project's text "~" means "about" or "distributed as", both \sim.
    "~": r"$\sim$",
    "<": "$<$",  # OT1 prints < as an inverted exclamation mark
    ">": "$>$",  # and > as an inverted question mark
    "|": r"\textbar{}",  # and | as an em dash
    # A cell opening with [ right after \\ or \midrule would be read as their optional argument.
    "[": "{[}",
    # A newline or tab inside a cell is a space; a blank line would end the tabular's paragraph.
    "\n": " ",
    "\t": " ",
}

# Every non-ASCII character a table may contain, and the LaTeX that prints it.
UNICODE_TO_LATEX = {
    # marks and symbols
    "±": r"$\pm$",
    # the math daggers: text mode \dag comes from the TS1 text-companion font, which a TeX
    # without cm-super (such as texlive-latex-base) embeds as a bitmap (Type 3) font
    "†": r"$\dagger$",
    "‡": r"$\ddagger$",
    "▽": r"$\bigtriangledown$",  # below the interpolation floor
    "◇": r"$\diamond$",  # self-reported: merged from a bundle, not verified
    "✗": r"$\times$",
    "×": r"$\times$",
    "—": "---",
    "–": "--",
    "−": "$-$",
    "≤": r"$\leq$",
    "≥": r"$\geq$",
    "≈": r"$\approx$",
    "≠": r"$\neq$",
    "→": r"$\rightarrow$",
    "∞": r"$\infty$",
    "·": r"$\cdot$",
    "…": r"\ldots{}",
    "°": r"$^\circ$",
    "²": "$^2$",
    "³": "$^3$",
    "\u00a0": "~",  # no-break space
    "‘": "`",
    "’": "'",
    "“": "``",
    "”": "''",
    # accented letters in names (Rössler)
    "ä": r"\"a",
    "ö": r"\"o",
    "ü": r"\"u",
    "Ä": r"\"A",
    "Ö": r"\"O",
    "Ü": r"\"U",
    "ß": r"\ss{}",
    "é": r"\'e",
    "è": r"\`e",
    "à": r"\`a",
    "ç": r"\c{c}",
    "ñ": r"\~n",
    # Greek letters (parameters and symbols), as math; omicron is the Latin o
    "α": r"$\alpha$",
    "β": r"$\beta$",
    "γ": r"$\gamma$",
    "δ": r"$\delta$",
    "ε": r"$\epsilon$",
    "ζ": r"$\zeta$",
    "η": r"$\eta$",
    "θ": r"$\theta$",
    "ι": r"$\iota$",
    "κ": r"$\kappa$",
    "λ": r"$\lambda$",
    "μ": r"$\mu$",
    "µ": r"$\mu$",  # the micro sign, a different code point from mu
    "ν": r"$\nu$",
    "ξ": r"$\xi$",
    "ο": "o",
    "π": r"$\pi$",
    "ρ": r"$\rho$",
    "σ": r"$\sigma$",
    "τ": r"$\tau$",
    "υ": r"$\upsilon$",
    "φ": r"$\phi$",
    "χ": r"$\chi$",
    "ψ": r"$\psi$",
    "ω": r"$\omega$",
    "Γ": r"$\Gamma$",
    "Δ": r"$\Delta$",
    "Θ": r"$\Theta$",
    "Λ": r"$\Lambda$",
    "Ξ": r"$\Xi$",
    "Π": r"$\Pi$",
    "Σ": r"$\Sigma$",
    "Υ": r"$\Upsilon$",
    "Φ": r"$\Phi$",
    "Ψ": r"$\Psi$",
    "Ω": r"$\Omega$",
}

_TRANSLATION = {**_SPECIAL, **UNICODE_TO_LATEX}
# Cells longer than this are prose (the reproduction report's "known differences"): wrapped.
_WRAP_CHARS = 60
_WRAP_WIDTH = r"0.4\linewidth"
_GAP = 0.018  # a column gap (2 x 3pt) as a share of a 345pt line
_MIN_SHARE = 0.04
_FLOOR_SHARE = 0.8  # a portrait table whose word floors take more of the line turns the page
_LANDSCAPE = 1.6  # a landscape line (textheight) over a portrait one, in the article class
_CHAR_SHARE = 0.0135  # one footnote-size character (about 4.5pt) as a share of that line
_STEM = re.compile(r"[A-Za-z0-9_.:-]+")


class LatexEncodingError(ValueError):
    """A character that has no LaTeX translation in :data:`UNICODE_TO_LATEX`."""


def escape(text: str) -> str:
    """``text`` as LaTeX text mode source: printable ASCII only.

    Raises :class:`LatexEncodingError` naming the first character it cannot translate."""
    pieces = []
    for ch in text:
        if ch in _TRANSLATION:
            pieces.append(_TRANSLATION[ch])
        elif " " <= ch <= "~":
            pieces.append(ch)
        else:
            raise LatexEncodingError(
                f"no LaTeX for {ch!r} (U+{ord(ch):04X} {unicodedata.name(ch, 'unnamed')}) in {text!r}: "
                f"add it to UNICODE_TO_LATEX in {__name__}"
            )
    out: list[str] = []
    for prev, piece in zip(["", *pieces], pieces, strict=False):
        # "--" would print an en dash (and "---" an em dash): keep hyphens typed by the caller apart.
        if prev.endswith("-") and piece.startswith("-"):
            out.append("{}")
        out.append(piece)
    return "".join(out)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _column_spec(column: list[str]) -> str:
    """``r`` for numbers (cells without a digit, such as the missing mark, do not count),
    ``l`` for the rest."""
    numbers = [c for c in column if any(ch.isdigit() for ch in c)]
    return "r" if numbers and all(_is_number(c) for c in numbers) else "l"


def _cell(text: str, wrap: bool) -> str:
    if not wrap:
        return escape(text)
    # A ragged-right \parbox rather than a p{} column: \raggedright in a p{} cell would redefine
    # the \\ that ends the row, and the array package's \arraybackslash would be one more package.
    return rf"\parbox[t]{{{_WRAP_WIDTH}}}{{\raggedright {escape(text)}\strut}}"


_WORD_BREAKS = re.compile(r"[\s/_-]+")


def _breakable(tex: str) -> str:
    """A line may break after a slash or an underscore (page paths, system names), and the
    cell's first word may be hyphenated (TeX never hyphenates a paragraph's first word)."""
    return r"\hspace{0pt}" + tex.replace("/", r"/\allowbreak{}").replace(r"\_", r"\_\allowbreak{}")


def _prose_widths(columns: list[list[str]], headers: Sequence[str]) -> tuple[list[float], bool]:
    """Each column's share of the line width for a prose table, and whether the table goes
    on landscape pages: shares by the column's longest cell (header included), capped so one
    long column cannot starve the rest, and never narrower than its longest word (LaTeX
    cannot break ``0.51,`` or ``rabinovich``); a table whose words do not fit the portrait
    line turns the page, where the line is 1.6 times longer."""
    cells = [[h, *column] for h, column in zip(headers, columns, strict=True)]
    longest = [min(max(len(c) for c in column), _WRAP_CHARS * 2) for column in cells]
    words = [max(len(w) for c in column for w in (_WORD_BREAKS.split(c) or [""])) for column in cells]
    room = 1.0 - _GAP * len(columns)  # what the column gaps (2 \tabcolsep each) leave
    landscape = sum(max(_MIN_SHARE, w * _CHAR_SHARE) for w in words) > room * _FLOOR_SHARE
    char = _CHAR_SHARE / _LANDSCAPE if landscape else _CHAR_SHARE
    room = 1.0 - _GAP / (_LANDSCAPE if landscape else 1.0) * len(columns)
    floor = [max(_MIN_SHARE, w * char) for w in words]
    rest = max(room - sum(floor), 0.0)
    return [round(f + rest * n / sum(longest), 3) for f, n in zip(floor, longest, strict=True)], landscape


def _prose_table(
    stem: str, title: str, headers: Sequence[str], rows: Sequence[Sequence[str]], columns: list[list[str]]
) -> list[str]:
    """A ``longtable`` of ragged-right ``p`` columns in footnote size: a table of sentences
    breaks across pages and wraps each cell in its column instead of shrinking to fit."""
    widths, landscape = _prose_widths(columns, headers)
    spec = "".join(rf">{{\raggedright\arraybackslash}}p{{{w}\linewidth}}" for w in widths)
    head = " & ".join(escape(h) for h in headers) + r" \\"
    table = [
        r"\begingroup\footnotesize",
        r"\setlength{\tabcolsep}{3pt}",
        rf"\begin{{longtable}}{{{spec}}}",
        rf"\caption{{{escape(title)}}}\label{{tab:{stem}}} \\",
        r"\toprule",
        head,
        r"\midrule",
        r"\endfirsthead",
        r"\toprule",
        head,
        r"\midrule",
        r"\endhead",
        r"\bottomrule",
        r"\endlastfoot",
        *(" & ".join(_breakable(escape(c)) for c in row) + r" \\" for row in rows),
        r"\end{longtable}",
        r"\endgroup",
    ]
    return [r"\begin{landscape}", *table, r"\end{landscape}"] if landscape else table


def latex_table(
    stem: str,
    title: str,
    headers: Sequence[str],
    rows: Sequence[Sequence[str]],
    notes: Sequence[str] = (),
) -> str:
    """The source of ``stem``.tex: a ``table`` float with ``\\caption{title}``,
    ``\\label{tab:stem}``, a booktabs ``tabular`` of ``headers`` and ``rows``, and the notes
    as a small paragraph under it. A table with more than one column of prose (cells over
    ``_WRAP_CHARS`` characters) is a page-breaking ``longtable`` at the line width instead."""
    if not _STEM.fullmatch(stem):
        raise ValueError(f"stem {stem!r} is not a usable label: letters, digits and _ . : - only")
    for row in rows:
        if len(row) != len(headers):
            raise ValueError(f"row {list(row)!r} has {len(row)} cells for {len(headers)} headers")
    columns = [[row[i] for row in rows] for i in range(len(headers))]
    wrap = [any(len(c) > _WRAP_CHARS for c in column) for column in columns]
    notes_lines = [r"{\footnotesize\raggedright", *(escape(n) + r"\par" for n in notes), "}"] if notes else []
    header_line = (
        f"% {stem}.tex, written by {__name__}: needs \\usepackage{{{','.join(PACKAGES)}}}; "
        f"\\input{{{stem}}} it."
    )
    if sum(wrap) > 1:
        return (
            "\n".join([header_line, *_prose_table(stem, title, headers, rows, columns), *notes_lines]) + "\n"
        )
    spec = "".join(_column_spec(column) for column in columns)
    body = [" & ".join(escape(h) for h in headers) + r" \\", r"\midrule"]
    body += [" & ".join(_cell(c, w) for c, w in zip(row, wrap, strict=True)) + r" \\" for row in rows]
    lines = [
        header_line,
        r"\begin{table}[htbp]",
        r"\centering",
        rf"\caption{{{escape(title)}}}",
        rf"\label{{tab:{stem}}}",
        # Shrunk to the line width only when wider than it; narrow tables keep their size.
        r"\resizebox{\ifdim\width>\linewidth\linewidth\else\width\fi}{!}{%",
        rf"\begin{{tabular}}{{{spec}}}",
        r"\toprule",
        *body,
        r"\bottomrule",
        r"\end{tabular}%",
        "}",
    ]
    if notes:
        lines += [r"\par\smallskip", *notes_lines]
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"

"""The LaTeX tables: escaping of every special character and every mark the renderers use,
and the written .tex files, compiled with pdflatex where it is installed and checked as
source everywhere."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from pidm_bench.render.aggregate import condition_stats
from pidm_bench.render.formats import write_table
from pidm_bench.render.latex import PACKAGES, UNICODE_TO_LATEX, LatexEncodingError, escape, latex_table
from pidm_bench.render.leaderboard import leaderboard_notes
from pidm_bench.render.publish import write_leaderboard_tables
from pidm_bench.render.reproduction import write_reproduction
from pidm_bench.render.tables import write_tables
from pidm_bench.store.results import load_records

# one worker runs this module: its module fixtures are built once (pytest-xdist loadgroup)
pytestmark = pytest.mark.xdist_group("latex")

REPO = Path(__file__).resolve().parents[1]
PDFLATEX = shutil.which("pdflatex")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("\\", r"\textbackslash{}"),
        ("{", r"\{"),
        ("}", r"\}"),
        ("$", r"$\$$"),
        ("&", r"\&"),
        ("#", r"\#"),
        ("%", r"\%"),
        ("_", r"\_"),
        ("^", r"\textasciicircum{}"),
        ("~", r"$\sim$"),
        ("<", "$<$"),
        (">", "$>$"),
        ("|", r"\textbar{}"),
        ("[", "{[}"),
        ("a\nb\tc", "a b c"),
    ],
)
def test_special_characters_are_escaped(text: str, expected: str) -> None:
    assert escape(text) == expected


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("±", r"$\pm$"),
        ("†", r"$\dagger$"),
        ("✗", r"$\times$"),
        ("×", r"$\times$"),
        ("—", "---"),
        ("Rössler", r"R\"ossler"),
        ("≥", r"$\geq$"),
        ("≤", r"$\leq$"),
        ("λ", r"$\lambda$"),
        ("σ", r"$\sigma$"),
        ("ρ", r"$\rho$"),
        ("β", r"$\beta$"),
    ],
)
def test_unicode_marks_become_latex_commands(text: str, expected: str) -> None:
    assert escape(text) == expected


def test_every_mapping_is_printable_ascii() -> None:
    for char, latex in UNICODE_TO_LATEX.items():
        assert not char.isascii(), char
        assert re.fullmatch(r"[ -~]+", latex), (char, latex)


def test_every_mark_in_the_table_sources_is_mapped() -> None:
    """A mark added to a renderer, the paper's reference tables or a system's title must be
    added to the mapping too (their docstrings are scanned as well: cheap, and on the safe side)."""
    sources = [
        *(REPO / "pidm_bench" / "render").glob("*.py"),
        *(REPO / "pidm_bench" / "reference").glob("*.json"),
        *(REPO / "pidm_bench" / "systems").glob("*.py"),
    ]
    unmapped = {
        (char, path.name)
        for path in sources
        for char in path.read_text(encoding="utf-8")
        if not char.isascii() and char not in UNICODE_TO_LATEX
    }
    assert not unmapped


def test_caller_hyphens_stay_hyphens() -> None:
    assert escape("pidm-dp") == "pidm-dp"
    assert escape("--set") == "-{}-set"  # not an en dash
    assert escape("a-—b") == "a-{}---b"  # a hyphen, then the em dash


@pytest.mark.parametrize("text", ["snow ☃", "bell \x07"])
def test_unmapped_character_raises_naming_it(text: str) -> None:
    char = text[-1]
    with pytest.raises(LatexEncodingError, match=f"U\\+{ord(char):04X}"):
        escape(text)


def test_unmapped_character_writes_no_tex(tmp_path: Path) -> None:
    with pytest.raises(LatexEncodingError, match="SNOWMAN"):
        write_table(tmp_path, "t", "title", ["a"], [["☃"]])
    assert not (tmp_path / "t.tex").exists()


def test_table_layout() -> None:
    tex = latex_table("lyapunov_id", "MLE (ID)", ["system", "x"], [["lorenz63", "0.5"], ["rossler", "—"]])
    for part in (
        r"\begin{table}",
        r"\caption{MLE (ID)}",
        r"\label{tab:lyapunov_id}",
        r"\begin{tabular}{lr}",  # numbers right-aligned; the missing mark does not count
        r"\toprule",
        r"\midrule",
        r"\bottomrule",
        r"\end{table}",
    ):
        assert part in tex
    assert r"\footnotesize" not in tex  # no notes, no notes paragraph


def test_prose_columns_wrap() -> None:
    tex = latex_table("t", "t", ["note"], [["word " * 20]])
    assert r"\parbox[t]" in tex


def test_a_table_of_prose_breaks_across_pages_at_the_line_width_instead_of_shrinking() -> None:
    rows = [["word " * 15, "text " * 40, "0.5", "holds"]] * 3
    tex = latex_table("verdict", "Verdict", ["claim", "test", "effect", "verdict"], rows, ["a note"])
    assert r"\begin{longtable}" in tex and r"\resizebox" not in tex and r"\endhead" in tex
    widths = [float(w) for w in re.findall(r"p\{([0-9.]+)\\linewidth\}", tex)]
    assert len(widths) == 4 and 0.9 < sum(widths) + 4 * 0.018 <= 1.0 and min(widths) >= 0.04
    assert widths[1] > widths[0] > widths[2]  # the longest prose gets the most room


@pytest.mark.parametrize(("stem", "headers", "rows"), [("a b", ["a"], [["1"]]), ("t", ["a", "b"], [["1"]])])
def test_bad_input_raises(stem: str, headers: list[str], rows: list[list[str]]) -> None:
    with pytest.raises(ValueError):
        latex_table(stem, "title", headers, rows)


@pytest.fixture(scope="module")
def tex_files(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """A table with every mark and special character, and the real leaderboard, paper
    tables and reproduction report rendered from the committed records."""
    out = tmp_path_factory.mktemp("latex")
    marks = "± † ✗ — Rössler × ≥ ≤ λ σ ρ β ~ % _ & # $ ^ { } \\ < > |"
    paths = write_table(
        out / "representative",
        "representative",
        f"All marks: {marks}",
        ["method", "λ_base", "RMSE mean ± std", "95% CI", "MAPE % (mean)", "p ≤ 0.05 & #"],
        [
            ["enks †", "0.5", "2.851 ± 1.539 (1✗)", "[11.25, 18.16]", "—", "p<0.001"],
            ["[bracket] first", "1", "σρβ", "{a} $b$ c^2", "50%", "back\\slash | --set"],
            ["Rössler", "—", "~0.5 ≥ x ≤ y", "1e4 × 2", "—", f"prose long enough to wrap: {marks} " * 2],
        ],
        [f"note with {marks}", "second note"],
    )
    results = REPO / "leaderboard" / "results"
    records = load_records(results, "cpu")  # the leaderboard's LaTeX alone: no site, no grid
    stats = condition_stats(records, "pidm-dp")
    notes = leaderboard_notes(records, results, "cpu", "pidm-dp", False)
    real = [
        *write_leaderboard_tables(stats, notes, out_dir=out, reference="pidm-dp"),
        *write_tables(results, "cpu", out),
        *write_reproduction(results, "cpu", out),
    ]
    tex = [p for p in [*paths, *real] if p.suffix == ".tex"]
    assert len(tex) >= 10  # the representative table, 2 leaderboards, 7 paper tables, the report
    return tex


def _without_escapes_and_comments(source: str) -> str:
    """The source with control symbols (\\{, \\$, \\\\, ...) and comments removed, so the
    braces and dollars left are the ones that must balance."""
    source = re.sub(r"\\.", "", source)
    return "\n".join(line.split("%", 1)[0] for line in source.splitlines())


def test_tex_source(tex_files: list[Path]) -> None:
    for path in tex_files:
        source = path.read_text(encoding="utf-8")
        assert re.fullmatch(r"[ -~\n]*", source), f"{path.name}: not printable ASCII"
        bare = _without_escapes_and_comments(source)
        depth = 0
        for char in bare:
            depth += {"{": 1, "}": -1}.get(char, 0)
            assert depth >= 0, f"{path.name}: unbalanced braces"
        assert depth == 0, f"{path.name}: unbalanced braces"
        assert bare.count("$") % 2 == 0, f"{path.name}: unbalanced math"
        # a table is labelled tab:<stem>, each table of a document tab:<stem>-<section>
        label = rf"\\label{{tab:{re.escape(path.stem)}(-[\w.:-]+)?}}"
        assert re.search(label, source), f"{path.name}: no label"
        floats = source.count(r"\begin{table}") + source.count(r"\begin{longtable}")
        ends = source.count(r"\end{table}") + source.count(r"\end{longtable}")
        assert floats and floats == ends, f"{path.name}: {floats} tables opened, {ends} closed"
        for part in (r"\caption{", r"\toprule", r"\midrule", r"\bottomrule"):
            assert part in source, f"{path.name}: no {part}"


@pytest.mark.skipif(PDFLATEX is None, reason="pdflatex is not installed")
def test_tex_compiles(tex_files: list[Path], tmp_path: Path) -> None:
    """Each table in a minimal document with only the packages latex.py documents."""
    failures = []
    for path in tex_files:
        doc = tmp_path / f"doc_{path.stem}.tex"
        doc.write_text(
            "\\documentclass{article}\n"
            f"\\usepackage{{{','.join(PACKAGES)}}}\n"
            "\\begin{document}\n"
            f"{path.read_text(encoding='utf-8')}"
            "\\end{document}\n",
            encoding="utf-8",
        )
        run = subprocess.run(
            [PDFLATEX, "-interaction=nonstopmode", "-halt-on-error", doc.name],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
        log = doc.with_suffix(".log").read_text(encoding="latin-1")
        aux = doc.with_suffix(".aux").read_text(encoding="latin-1")
        # A missing glyph is dropped silently, an overfull box means the table did not fit the
        # line, and a generated .pk font is a bitmap (Type 3) font in the PDF: all three compile.
        problems = [w for w in ("Missing character", "Overfull \\hbox") if w in log]
        problems += re.findall(r"[\w.-]+\.\d+pk", log.replace("\n", ""))
        if run.returncode != 0 or problems or f"\\newlabel{{tab:{path.stem}" not in aux:
            failures.append(f"{path.name}: rc {run.returncode} {problems}\n{run.stdout[-1500:]}")
    assert not failures, "\n\n".join(failures)

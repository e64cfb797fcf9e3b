"""The small failures: a results file that cannot be written is one line before any
method runs; a board of perfect scores (RMSE 0) still draws its log-scaled figure; markup
in a method's name stays text in the Markdown tables (the HTML escapes it already)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pidm_bench.cli import main
from pidm_bench.render.formats import Section, write_document, write_table
from pidm_bench.render.site import figures
from pidm_bench.store.results import load_records

_RUN = ["run", "--method", "linear-interp", "--system", "lorenz63", "--split", "id,ood", "--trials", "2"]


def _run_exit(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exit_info:
        raise SystemExit(main(argv))
    return exit_info.value.code


@pytest.mark.parametrize(
    ("block", "message"),
    [
        # a folder where the second condition's file should be: the first used to run, then a traceback
        ("smoke/linear-interp/lorenz63-ood.jsonl/", "lorenz63-ood.jsonl cannot be written (Is a directory)"),
        ("smoke/linear-interp", "linear-interp is a file, not a folder"),
    ],
)
def test_an_unwritable_results_file_is_one_line_before_the_method_runs(results_dir, capsys, block, message):
    target = results_dir / block
    target.parent.mkdir(parents=True)
    target.mkdir() if block.endswith("/") else target.write_text("")
    code = _run_exit([*_RUN, "--profile", "smoke", "--results", str(results_dir), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert load_records(results_dir) == []  # not a trial of the writable condition ran


def test_a_board_of_perfect_scores_draws_its_log_scaled_figure(tmp_path):
    scores = {"a": np.zeros(5), "b": np.zeros(5)}
    colors = figures.method_colors(list(scores))
    path = figures.boxplot(scores, {m: m for m in scores}, colors, 0.0, "perfect", tmp_path / "b.svg")
    assert path.is_file() and path.read_text().startswith("<?xml")


_NAMES = ["a|b", "*x*", "<b>bold</b>", "_y_", "[link](http://x)", "two\nlines"]


def _cells(line: str) -> list[str]:
    """The cells of a Markdown table row, split where GitHub splits them (unescaped pipes)."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


@pytest.mark.parametrize("writer", ["table", "document"])
def test_markup_in_a_method_name_stays_text_in_the_markdown_table(tmp_path, writer):
    rows = [[name, "1.2345", "p<0.001"] for name in _NAMES]
    headers = ["method", "rmse", "p"]
    if writer == "table":
        write_table(tmp_path, "t", "T", headers, rows)
    else:
        write_document(tmp_path, "t", "T", [Section("s", "S", headers, rows)])
    table = [line for line in (tmp_path / "t.md").read_text().splitlines() if line.startswith("|")]
    body = [_cells(line) for line in table[2:]]
    assert len(body) == len(_NAMES) and all(len(cells) == 3 for cells in body)
    assert [cells[0] for cells in body] == [
        r"a\|b",
        r"\*x\*",
        r"\<b>bold\</b>",
        r"\_y\_",
        r"[link\](http://x)",
        "two lines",
    ]
    assert all(cells[2] == "p<0.001" for cells in body)  # text that is no markup is left as it is
    page = (tmp_path / "t.html").read_text()
    assert "&lt;b&gt;bold&lt;/b&gt;" in page and "<b>bold</b>" not in page

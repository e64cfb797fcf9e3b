"""Rendering the leaderboard and its site (``write_leaderboard``: the tables in Markdown and
LaTeX, the observation grid, every HTML page and figure) from a small results folder: two
fast methods at the smoke profile on two systems (``smoke_results``), into a fresh folder
each round."""

from __future__ import annotations

import itertools

import pytest

from pidm_bench.render.publish import write_leaderboard


@pytest.mark.benchmark(group="render")
def test_render_site(pedantic, tmp_path, smoke_results) -> None:
    results, profile = smoke_results
    rounds = itertools.count()

    def out_dir():  # untimed: a new, empty folder per round
        return (tmp_path / f"site-{next(rounds)}",), {}

    paths = pedantic(
        lambda out: write_leaderboard(results, profile, out, reference="linear-interp"),
        rounds=3,
        setup=out_dir,
        warmup_rounds=1,
    )
    assert any(p.name == "index.html" for p in paths)

"""Writing the dynamics cards of the suite's systems: each system's card
(:func:`pidm_bench.store.dynamics_card.system_card`) is computed in its own process, one
thread each, and written as ``<out>/dynamics/<system>.json`` with its Markdown
(:func:`pidm_bench.render.dynamics.render_card`) beside it as ``<system>.md``."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch

from pidm_bench.render.dynamics import render_card
from pidm_bench.store.dynamics_card import system_card


def write_dynamics_cards(out_dir: Path, systems: list[str], workers: int = 1) -> list[Path]:
    """Write ``out_dir/dynamics/<system>.json`` (the full card) and ``<system>.md`` (the
    short one) for each system, ``workers`` systems at a time in their own processes (one
    thread each); returns the paths written."""
    folder = Path(out_dir) / "dynamics"
    folder.mkdir(parents=True, exist_ok=True)
    if workers <= 1:
        cards = [system_card(name) for name in systems]
    else:
        with ProcessPoolExecutor(workers, initializer=_one_thread) as pool:
            cards = list(pool.map(system_card, systems))
    written = []
    for name, card in zip(systems, cards, strict=True):
        json_path, md_path = folder / f"{name}.json", folder / f"{name}.md"
        json_path.write_text(card.to_json())
        md_path.write_text(render_card(card))
        written += [json_path, md_path]
    return written


def _one_thread() -> None:
    torch.set_num_threads(1)  # the systems share the cores: one thread each

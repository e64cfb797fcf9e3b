"""The lambda_base ablation (paper Table ablation): the same method run with the physics
weight overridden, N = 5 ID trials per value."""

from __future__ import annotations

from pathlib import Path

from pidm_bench.render.aggregate import condition_row, condition_stats
from pidm_bench.render.formats import MISSING, fmt, write_table
from pidm_bench.store.results import load_records
from pidm_bench.systems import SYSTEM_NAMES


def ablation_label(method: str, lam: float) -> str:
    """The results label of one ablation run, e.g. ``pidm-dp@lambda=0.5``."""
    return f"{method}@lambda={lam:g}"


def ablation_rows(
    results_dir: Path, profile: str, method: str, lambdas: list[float]
) -> tuple[list[str], list[list[str]]]:
    """Rows lambda_base, columns systems: mean RMSE over the ID trials."""
    stats = condition_stats(load_records(results_dir, profile)) if results_dir.is_dir() else None
    headers = ["lambda_base", *SYSTEM_NAMES]
    rows = []
    for lam in lambdas:
        row = [fmt(lam, 1)]
        for system in SYSTEM_NAMES:
            hit = condition_row(stats, ablation_label(method, lam), system, "id")
            row.append(MISSING if hit is None else fmt(hit.rmse_mean))
        rows.append(row)
    return headers, rows


def render_ablation(results_dir: Path, profile: str, method: str, lambdas: list[float], out_dir: Path) -> str:
    paths = write_table(
        out_dir / "tables",
        "ablation",
        f"Physics weight ablation of {method} (ID)",
        *ablation_rows(results_dir, profile, method, lambdas),
        [f"profile {profile}; mean RMSE over the first 5 ID trials per system."],
    )
    return paths[0].read_text()

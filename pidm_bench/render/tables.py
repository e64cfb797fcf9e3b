"""``pidm-bench tables``: the paper's tables filled from our results (missing cells shown
as such): grand summary, SOA comparison, Lyapunov, system identification, lambda ablation
and timing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.render.ablation import ablation_rows
from pidm_bench.render.aggregate import condition_row, condition_stats, latest, truth_mle
from pidm_bench.render.formats import MISSING, fmt, mean_std, write_table
from pidm_bench.results import load_records, records_frame
from pidm_bench.statistics import significance_label, summarise
from pidm_bench.systems import SYSTEM_NAMES, get_system

GRAND = ["pidm-dp", "pure-ai", "ddpm-prior", "enkf", "enkf-aug", "enks"]
SOA = ["pidm-dp", "csdi", "gru-ode", "esn"]


def rmse_table(
    stats: pd.DataFrame, methods: list[str], compared: str | None = None
) -> tuple[list[str], list[list[str]]]:
    """System x split rows, one mean ± std column per method, and, with ``compared``, the
    significance of that method against the reference ``stats`` was computed with."""
    headers = ["system", "split", *methods]
    if compared:
        headers.append(f"{compared} vs reference")
    rows = []
    for system in SYSTEM_NAMES:
        for split in ("id", "ood"):
            row = [system, split]
            for m in methods:
                c = condition_row(stats, m, system, split)
                row.append(MISSING if c is None else mean_std(c.rmse_mean, c.rmse_std))
            if compared:
                c = condition_row(stats, compared, system, split)
                row.append(MISSING if c is None else significance_label(c.get("p_vs_reference", np.nan)))
            rows.append(row)
    return headers, rows


def lyapunov_rows(stats: pd.DataFrame, split: str) -> tuple[list[str], list[list[str]]]:
    methods = ["pidm-dp", "pure-ai", "ddpm-prior", "enkf", "enks"]
    headers = ["system", "ground truth", *methods]
    rows = []
    for system in SYSTEM_NAMES:
        rows.append(
            [
                system,
                fmt(truth_mle(stats, system, split), 3),
                *[
                    MISSING
                    if (c := condition_row(stats, m, system, split)) is None
                    else fmt(c.mle_reconstruction, 3)
                    for m in methods
                ],
            ]
        )
    return headers, rows


def sysid_rows(records: list[dict], method: str = "pidm-dp") -> tuple[list[str], list[list[str]]]:
    """MAPE per parameter on ID with a bootstrap 95% CI, beside the midpoint-estimator floor."""
    frame = latest(records_frame(records))
    headers = ["system", "parameter", "MAPE %", "95% CI", "midpoint floor %", "n"]
    rows = []
    for system in SYSTEM_NAMES:
        g = (
            frame[
                (frame.method == method)
                & (frame.system == system)
                & (frame.split == "id")
                & (frame.status != "failed")
            ]
            if not frame.empty
            else frame
        )
        for name in get_system(system).param_names:
            col = f"m.mape.{name}"
            if g.empty or col not in g:
                rows.append([system, name, MISSING, MISSING, MISSING, "0"])
                continue
            s = summarise(g[col].to_numpy(dtype=float))
            floor = np.nanmean(g[f"m.mape_midpoint.{name}"].to_numpy(dtype=float))
            rows.append(
                [
                    system,
                    name,
                    fmt(s.mean, 2),
                    f"[{fmt(s.ci_low, 2)}, {fmt(s.ci_high, 2)}]",
                    fmt(float(floor), 2),
                    str(s.n),
                ]
            )
    return headers, rows


def timing_rows(records: list[dict]) -> tuple[list[str], list[list[str]]]:
    frame = latest(records_frame(records))
    methods = ["pidm-dp", "pure-ai", "ddpm-prior", "enkf", "enks", "csdi", "gru-ode", "esn"]
    headers = ["system", *[f"{m} (s)" for m in methods]]
    rows = []
    for system in SYSTEM_NAMES:
        row = [system]
        for m in methods:
            g = frame[(frame.method == m) & (frame.system == system)] if not frame.empty else frame
            if g.empty:
                row.append(MISSING)
                continue
            t = g["t.reconstruct_seconds"].to_numpy(dtype=float)
            row.append(mean_std(float(np.mean(t)), float(np.std(t, ddof=1)) if len(t) > 1 else np.nan, 3))
        rows.append(row)
    return headers, rows


def write_tables(results_dir: Path, profile: str, out_dir: Path) -> list[Path]:
    records = load_records(results_dir, profile)
    stats = condition_stats(records, reference="enkf")
    if stats.empty:
        stats = pd.DataFrame(columns=["method", "system", "split"])
    out_dir = out_dir / "tables"
    common = [f"profile {profile}; {MISSING} = no results yet."]
    rmse_common = [*common, "RMSE mean ± std (ddof 1), physical units, paper scoring."]
    paths = []
    paths += write_table(
        out_dir,
        "grand_summary",
        "Reconstruction RMSE (paper Table grand summary)",
        *rmse_table(stats, GRAND, "pidm-dp"),
        rmse_common
        + [
            "Last column: paired two-sided Wilcoxon signed-rank test, pidm-dp vs enkf.",
            "The paper's 'Pure AI' ran unguided (our ddpm-prior); pure-ai here keeps "
            "the data guidance as the paper's text describes.",
        ],
    )
    soa_stats = condition_stats(records, reference="pidm-dp") if records else stats
    paths += write_table(
        out_dir,
        "soa",
        "Extended state-of-the-art comparison (paper Table SOA)",
        *rmse_table(soa_stats, SOA),
        rmse_common,
    )
    for split in ("id", "ood"):
        paths += write_table(
            out_dir,
            f"lyapunov_{split}",
            f"Maximal Lyapunov exponent ({split.upper()})",
            *lyapunov_rows(stats, split),
            common
            + [
                "Rosenstein estimate on the reconstruction itself (the paper "
                "re-integrated each method's ODE instead); mean over trials."
            ],
        )
    paths += write_table(
        out_dir,
        "sysid",
        "Implicit system identification (ID)",
        *sysid_rows(records),
        common
        + [
            "Midpoint floor: the MAPE of always answering the training-range "
            "midpoint; an estimate is informative only below it."
        ],
    )
    paths += write_table(
        out_dir,
        "ablation",
        "Physics weight ablation (ID, N = 5)",
        *ablation_rows(results_dir / "ablation", profile, "pidm-dp", [0.0, 0.5, 1.0, 2.0, 5.0]),
        rmse_common,
    )
    paths += write_table(
        out_dir,
        "timing",
        "Reconstruction time per trajectory",
        *timing_rows(records),
        common
        + [
            "Seconds per trajectory on the machine recorded in each result's "
            "provenance (batch wall time / batch size)."
        ],
    )
    return paths

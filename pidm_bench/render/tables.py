"""``pidm-bench tables``: the paper's tables filled from our results (missing cells shown
as such): grand summary, SOA comparison, Lyapunov, system identification, lambda ablation
and timing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.data.splits import TEST_SPLITS
from pidm_bench.render.ablation import ablation_rows
from pidm_bench.render.aggregate import (
    SCORE,
    condition_row,
    condition_stats,
    latest,
    spectral_regimes,
    truth_mle,
)
from pidm_bench.render.formats import MISSING, fmt, mean_std, write_table
from pidm_bench.render.leaderboard import directed, dirty_note
from pidm_bench.science.statistics import summarise
from pidm_bench.store.dynamics_card import DynamicsCard, load_cards
from pidm_bench.store.results import load_records, records_frame
from pidm_bench.systems import SYSTEM_NAMES, get_system

GRAND = ["pidm-dp", "pure-ai", "ddpm-prior", "enkf", "enkf-aug", "enks", "enks-aug"]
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
        for split in TEST_SPLITS:
            row = [system, split]
            for m in methods:
                c = condition_row(stats, m, system, split)
                row.append(MISSING if c is None else mean_std(c.rmse_mean, c.rmse_std))
            if compared:
                c = condition_row(stats, compared, system, split)
                row.append(
                    MISSING
                    if c is None
                    else directed(c.get("p_vs_reference", np.nan), c.get("direction_vs_reference", ""))
                )
            rows.append(row)
    return headers, rows


def lyapunov_rows(stats: pd.DataFrame, split: str) -> tuple[list[str], list[list[str]]]:
    methods = ["pidm-dp", "pure-ai", "ddpm-prior", "enkf", "enkf-aug", "enks", "enks-aug"]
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


def estimators(records: list[dict]) -> list[str]:
    """Every method whose records say it estimates parameters, the paper's first."""
    found = {r["method"] for r in records if "estimates-parameters" in (r.get("capabilities") or [])}
    order = ["enkf-aug", "enks-aug", "pidm-dp", "pure-ai", "ddpm-prior"]
    return [m for m in order if m in found] + sorted(found - set(order))


def sysid_rows(records: list[dict]) -> tuple[list[str], list[list[str]]]:
    """One row per system, parameter and split: the midpoint floor, then per estimating
    method its MAPE with a bootstrap 95% CI and the correlation of estimate and truth
    across the trials; ▽ marks a MAPE above the floor."""
    frame = latest(records_frame(records))
    methods = estimators(records)
    headers = [
        "system",
        "parameter",
        "split",
        "midpoint floor %",
        *[f"{m} MAPE % [95% CI], r" for m in methods],
    ]
    rows = []
    for system in SYSTEM_NAMES:
        for name in get_system(system).param_names:
            for split in TEST_SPLITS:
                cond = frame[(frame.system == system) & (frame.split == split)] if not frame.empty else frame
                floor_col = f"m.mape_midpoint.{name}"
                floor = float(np.nanmean(cond[floor_col])) if floor_col in cond and len(cond) else np.nan
                cells = [_estimate_cell(cond[cond.method == m], name, floor) for m in methods]
                rows.append([system, name, split, fmt(floor, 1), *cells])
    return headers, rows


def _estimate_cell(g: pd.DataFrame, name: str, floor: float) -> str:
    col, est = f"m.mape.{name}", f"m.param_estimates.{name}"
    if g.empty or col not in g or g[col].isna().all():
        return MISSING
    s = summarise(g[col].to_numpy(dtype=float))
    estimates = g[est].to_numpy(dtype=float)
    truth = _truth(g, name, estimates)
    ok = np.isfinite(estimates) & np.isfinite(truth)
    r = (
        float(np.corrcoef(estimates[ok], truth[ok])[0, 1])
        if ok.sum() > 2 and np.ptp(estimates[ok]) > 0
        else np.nan
    )
    mark = " ▽" if np.isfinite(floor) and s.mean > floor else ""
    return f"{fmt(s.mean, 1)} [{fmt(s.ci_low, 1)}, {fmt(s.ci_high, 1)}], r {fmt(r, 2)}{mark}"


def _truth(g: pd.DataFrame, name: str, estimates: np.ndarray) -> np.ndarray:
    """The true parameter per trial, recovered from the estimate and its signed error: the
    records keep |p_hat - p| / |p| only, so the truth comes from the frozen test set."""
    from pidm_bench.data.api import load_test_set

    system, split = g["system"].iloc[0], g["split"].iloc[0]
    ts = load_test_set(system, split)
    j = list(get_system(system).param_names).index(name)
    return ts.params[g["trial"].to_numpy(dtype=int), j]


def regime_rows(records: list[dict], cards: dict[str, DynamicsCard]) -> tuple[list[str], list[list[str]]]:
    """Each condition broken down by the regime of its trials (from their Lyapunov spectra):
    mean RMSE (paper scoring) per method and regime, with the number of trials."""
    frame = latest(records_frame(records))
    regimes = spectral_regimes(cards)
    methods = sorted(frame.method.unique()) if not frame.empty else []
    headers = ["system", "split", "regime", "trials", *methods]
    rows = []
    if frame.empty or not regimes:
        return headers, rows
    frame = frame.assign(
        spectral=[regimes.get((r.system, r.split, int(r.trial))) for r in frame.itertuples()]
    )
    for system in SYSTEM_NAMES:
        for split in TEST_SPLITS:
            cond = frame[(frame.system == system) & (frame.split == split) & frame.spectral.notna()]
            for regime, g in cond.groupby("spectral"):
                trials = g.trial.nunique()
                cells = [
                    fmt(float(g[g.method == m][SCORE].mean()), 3) if (g.method == m).any() else MISSING
                    for m in methods
                ]
                rows.append([system, split, regime, str(trials), *cells])
    return headers, rows


def timing_rows(records: list[dict]) -> tuple[list[str], list[list[str]]]:
    frame = latest(records_frame(records))
    methods = [
        "pidm-dp",
        "pure-ai",
        "ddpm-prior",
        "enkf",
        "enkf-aug",
        "enks",
        "enks-aug",
        "csdi",
        "gru-ode",
        "esn",
    ]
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


def write_tables(results_dir: Path, profile: str, out_dir: Path, require_clean: bool = False) -> list[Path]:
    records = load_records(results_dir, profile)
    dirty = dirty_note(records, require_clean)
    stats = condition_stats(records, reference="enkf")
    if stats.empty:
        stats = pd.DataFrame(columns=["method", "system", "split"])
    out_dir = out_dir / "tables"
    common = [f"profile {profile}; {MISSING} = no results yet.", *records.notes(), *dirty]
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
    for split in TEST_SPLITS:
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
        "System identification: every method that estimates parameters (ID and OOD)",
        *sysid_rows(records),
        common
        + [
            "Midpoint floor: the MAPE of always answering the training-range midpoint; an estimate is "
            "informative only below it (▽: a mean MAPE above it). r: Pearson correlation of estimate and "
            "truth over the trials (1: the estimate tracks the parameter; the midpoint's is undefined).",
            "MAPE CI: BCa bootstrap 95% of the mean over the trials.",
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
        "regimes",
        "RMSE by regime (the Lyapunov spectrum of each trial's truth)",
        *regime_rows(records, load_cards(out_dir.parent)),
        common
        + [
            "Mean RMSE (physical units, paper scoring) of each method over the trials of that regime; "
            "the trials column counts them.",
            "Regimes from the QR (Benettin) spectrum of each test trajectory (dynamics cards): hyperchaotic "
            "(two or more positive exponents), chaotic (one), periodic (largest zero), fixed point (all "
            "negative); rendered once the cards exist (pidm-bench dynamics).",
        ],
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

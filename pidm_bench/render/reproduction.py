"""``pidm-bench compare-paper``: the reproduction report. Every cell of the paper's tables
(pidm_bench/reference/paper_tables.json) beside ours, with the known protocol differences
(facts about the paper's code) that explain each gap."""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import numpy as np
import pandas as pd

from pidm_bench.render.aggregate import condition_row, condition_stats, truth_mle
from pidm_bench.render.formats import MISSING, fmt, write_table
from pidm_bench.results import load_records
from pidm_bench.statistics import welch_from_summary

# What each of the paper's columns corresponds to here, and why the numbers can differ.
COLUMN_NOTES = {
    "pidm-dp": (
        "pidm-dp",
        "our cpu profile is a 215k-parameter network (Lorenz-96: 419k) trained for 70 "
        "epochs (45) in batches of 16 and a 200-step strided sampler (paper: 2.9M "
        "parameters, up to 80 epochs of batch 32, 1000 DDPM steps on a P100); the paper's "
        "code guided with the previous step's t and had no 1e4 rule",
    ),
    "pure-ai": (
        "ddpm-prior",
        "the paper's code switched the data term off too, so its Pure AI is "
        "unconditional sampling: compared with our ddpm-prior (pure-ai keeps the data "
        "guidance, as the text describes)",
    ),
    "enkf": (
        "enkf",
        "the paper's code augmented the parameters (our enkf-aug) and seeded the ensemble "
        "with the true x(0) + N(0, 2^2); ours starts from the training climatology with the "
        "true parameters (the text's oracle)",
    ),
    "csdi": (
        "csdi",
        "the paper's CSDI was a reduced time-only transformer whose parameter channels were "
        "never trained; its RMSE exceeds the attractor size. Ours at the cpu budget (the "
        "reference's 4 layers at half its width, 40 epochs of 100-step windows against the "
        "reference's 200, training masks in the benchmark's pattern, the median of 9 samples "
        "against 100; Hyper5D 5, Lorenz-96 2) is near linear interpolation on Rossler and "
        "Rabinovich-Fabrikant and behind it elsewhere: the network is under-trained",
    ),
    "gru-ode": (
        "gru-ode",
        "the paper's 'GRU-ODE' was a discrete GRUCell run open loop from 128-step "
        "windows; ours integrates a GRU-ODE with Bayesian jumps (De Brouwer et al.)",
    ),
    "esn": ("esn", "the paper's ESN had an off-by-one between training and test features"),
}
GENERAL_NOTES = [
    "Data: the paper's samples were spaced 0.0500294 (linspace bug) while guidance and EnKF assumed "
    "0.05; ours are exactly 0.05. Each of the paper's methods drew its own noise; ours are paired.",
    "About 37% of Lorenz ID and 62% of OOD trajectories settle on fixed points in the paper's data, and "
    "in ours (see 'pidm-bench datasets info'): RMSE means mix regimes.",
    "The paper's main-table std used ddof 0 and its SOA table ddof 1; ours is ddof 1 throughout.",
    "Lyapunov: the paper re-integrated each method's ODE for 8,000-20,000 steps from the reconstructed "
    "first point; ours is the Rosenstein estimate on the reconstruction itself.",
    "MAPE CI: the paper's '95% CI' is sem x t(0.975, n-1); ours is a BCa bootstrap.",
    "p (Welch): two-sided Welch t-test of our RMSE mean +- std (ddof 1, our N) against the paper's "
    "published mean +- std and N (30 in the main table, 10 in the SOA table); a large p means the "
    "paper's mean is within what our spread allows. The paper's trials are not ours, so no paired test.",
]


def paper_tables() -> dict:
    return json.loads(files("pidm_bench.reference").joinpath("paper_tables.json").read_text())


def _ours(stats: pd.DataFrame, method: str, system: str, split: str, column: str) -> float:
    row = condition_row(stats, method, system, split)
    return float("nan") if row is None else float(row.get(column, np.nan))


def reproduction_rows(records: list[dict]) -> tuple[list[str], list[list[str]]]:
    stats = condition_stats(records)
    paper = paper_tables()
    headers = [
        "table",
        "system",
        "split",
        "paper column",
        "paper",
        "ours (method)",
        "ours",
        "ratio",
        "p (Welch)",
        "known differences",
    ]
    rows = []
    for table in ("grand_summary", "soa"):
        for row in paper[table]["rows"]:
            for column in paper[table]["columns"]:
                ours_method, note = COLUMN_NOTES[column]
                ours = condition_row(stats, ours_method, row["system"], row["split"])
                value = float("nan") if ours is None else float(ours["rmse_mean"])
                published, published_std = row[column]
                ratio = value / published if np.isfinite(value) else float("nan")
                p = (
                    float("nan")
                    if ours is None  # the RMSE summary is over the trials that did not fail
                    else welch_from_summary(
                        value,
                        float(ours["rmse_std"]),
                        int(ours["n"] - ours["failed"]),
                        published,
                        published_std,
                        int(paper[table]["n_trials"]),
                    )
                )
                rows.append(
                    [
                        table,
                        row["system"],
                        row["split"],
                        column,
                        fmt(published),
                        ours_method,
                        fmt(value),
                        fmt(ratio, 2),
                        "<0.001" if p < 0.001 else fmt(p, 3),
                        note,
                    ]
                )
    for row in paper["lyapunov_id"]["rows"]:
        for column in paper["lyapunov_id"]["columns"]:
            if column == "ground_truth":
                value = truth_mle(stats, row["system"], "id")
                ours_method, note = "ground truth", "Rosenstein on our L = 1000 truth"
            else:
                ours_method, note = COLUMN_NOTES[column]
                value = _ours(stats, ours_method, row["system"], "id", "mle_reconstruction")
            rows.append(
                [
                    "lyapunov_id",
                    row["system"],
                    "id",
                    column,
                    fmt(row[column], 3),
                    ours_method,
                    fmt(value, 3),
                    MISSING,
                    MISSING,
                    note,
                ]
            )
    for row in paper["sysid_id"]["rows"]:
        value = _ours(stats, "pidm-dp", row["system"], "id", f"mape.{row['parameter']}")
        rows.append(
            [
                "sysid_id",
                row["system"],
                "id",
                f"MAPE {row['parameter']}",
                fmt(row["mape"], 2),
                "pidm-dp",
                fmt(value, 2),
                fmt(value / row["mape"], 2) if np.isfinite(value) else MISSING,
                MISSING,
                "median of the first 300 steps of the parameter channels, as the paper",
            ]
        )
    return headers, rows


def write_reproduction(results_dir: Path, profile: str, out_dir: Path) -> list[Path]:
    records = load_records(results_dir, profile)
    return write_table(
        out_dir,
        "reproduction",
        "Reproduction report: the paper beside pidm-bench",
        *reproduction_rows(records),
        [f"profile {profile}."] + GENERAL_NOTES,
    )

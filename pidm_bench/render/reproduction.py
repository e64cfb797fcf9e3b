"""``pidm-bench compare-paper``: the reproduction report. It opens with the verdict on each
of the paper's claims (``pidm_bench.render.verdict``), then sets every cell of the paper's
tables (pidm_bench/reference/paper_tables.json) beside ours: the grand summary, the SOA
comparison, the Lyapunov, identification, ablation and timing tables.

Agreement with a published number is claimed only by an equivalence test: two one-sided
Welch tests (TOST) that our mean is within 25% of the paper's, with the 95% CI of the ratio
ours / paper; a ratio CI that excludes 1 is a difference, anything else cannot be told. The
paper's main-table std (ddof 0) is converted to ddof 1 before any test. The known protocol
differences that explain a gap are footnotes, once per method.
"""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from pidm_bench.render.aggregate import condition_row, condition_stats
from pidm_bench.render.formats import MISSING, Section, fmt, write_document
from pidm_bench.render.leaderboard import dirty_note
from pidm_bench.render.verdict import HEADERS as VERDICT_HEADERS
from pidm_bench.render.verdict import verdict_rows
from pidm_bench.science.statistics import ALPHA, ddof1_std, equivalence_from_summary, summarise
from pidm_bench.store.dynamics_card import load_cards
from pidm_bench.store.results import latest, load_records, records_frame

MARGIN = 0.25  # "agrees": within 25% of the published mean, by TOST at level ALPHA

# Which of our methods each paper column is, and the known differences (one footnote each).
COLUMN_NOTES = {
    "pidm-dp": (
        "pidm-dp",
        "a",
        "our cpu profile is a smaller network trained for minutes on 2 CPU cores with a strided "
        "sampler (docs/tuning.md; paper: 2.9M parameters, up to 80 epochs of batch 32, 1000 DDPM steps on a "
        "P100); the paper's code guided with the previous step's t and had no 1e4 rule",
    ),
    "pure-ai": (
        "ddpm-prior",
        "b",
        "the paper's code switched the data term off too, so its Pure AI is unconditional sampling: "
        "compared with our ddpm-prior (our pure-ai keeps the data guidance, as the text describes)",
    ),
    "enkf": (
        "enkf",
        "c",
        "the paper's code augmented the parameters (our enkf-aug) and seeded the ensemble with the true "
        "x(0) + N(0, 2^2); ours starts from the training climatology with the true parameters (the text's "
        "oracle)",
    ),
    "csdi": (
        "csdi",
        "d",
        "the paper's CSDI was a reduced time-only transformer whose parameter channels were never trained; "
        "its RMSE exceeds the attractor size. Ours is the reference architecture at the tuned cpu budget",
    ),
    "gru-ode": (
        "gru-ode",
        "e",
        "the paper's 'GRU-ODE' was a discrete GRUCell run open loop from 128-step windows; ours integrates "
        "a GRU-ODE with Bayesian jumps (De Brouwer et al.)",
    ),
    "esn": ("esn", "f", "the paper's ESN had an off-by-one between training and test features"),
}
GENERAL_NOTES = [
    "Data: the paper's samples were spaced 0.0500294 (linspace bug) while guidance and EnKF assumed 0.05; "
    "ours are exactly 0.05. Each of the paper's methods drew its own noise; ours are paired.",
    "About 37% of Lorenz ID and 62% of OOD trajectories settle on fixed points in the paper's data, and in "
    "ours (see 'pidm-bench datasets info'): RMSE means mix regimes.",
    "Lyapunov: the paper re-integrated each method's ODE for 8,000-20,000 steps from the reconstructed "
    "first point; ours is the Rosenstein estimate on the reconstruction itself.",
    "The paper's '95% CI' of a MAPE is sem x t(0.975, n-1); ours is a BCa bootstrap.",
]
AGREEMENT_NOTE = (
    f"Agreement: 'agrees' when two one-sided Welch tests put our mean within {MARGIN:.0%} of the paper's "
    f"(TOST p < {ALPHA:g}); 'differs' when the 95% CI of the ratio ours / paper excludes 1; otherwise "
    "'cannot tell' (a non-significant difference is not agreement). The paper's trials are not ours, so no "
    "paired test is possible."
)


def paper_tables() -> dict:
    return json.loads(files("pidm_bench.reference").joinpath("paper_tables.json").read_text())


def agreement(ours: pd.Series | None, mean: float, std: float, n: int) -> tuple[str, str, str]:
    """(ratio [CI], TOST p, label) of our condition row against a published mean and std."""
    if ours is None or not np.isfinite(ours["rmse_mean"]):
        return MISSING, MISSING, "cannot tell"
    e = equivalence_from_summary(
        float(ours["rmse_mean"]), float(ours["rmse_std"]), int(ours["n"]), mean, std, n, MARGIN
    )
    if not np.isfinite(e.ratio):
        return MISSING, MISSING, "cannot tell"
    label = (
        "agrees" if e.equivalent else ("differs" if e.ratio_low > 1 or e.ratio_high < 1 else "cannot tell")
    )
    return f"{e.ratio:.2f} [{e.ratio_low:.2f}, {e.ratio_high:.2f}]", fmt(e.p_tost, 3), label


def rmse_section(paper: dict, stats: pd.DataFrame, table: str, title: str, ddof0: bool) -> Section:
    spec = paper[table]
    n = int(spec["n_trials"])
    headers = [
        "system",
        "split",
        "paper column",
        "paper (ddof 1)",
        "ours",
        "ours / paper [95% CI]",
        "TOST p",
        "agreement",
    ]
    rows = []
    for row in spec["rows"]:
        for column in spec["columns"]:
            method, mark, _ = COLUMN_NOTES[column]
            mean, std = row[column]
            std = ddof1_std(std, n) if ddof0 else std
            ours = condition_row(stats, method, row["system"], row["split"])
            ratio, p, label = agreement(ours, mean, std, n)
            ours_text = MISSING if ours is None else f"{ours['rmse_mean']:.4f} ± {ours['rmse_std']:.4f}"
            rows.append(
                [
                    row["system"],
                    row["split"],
                    f"{column} [{mark}] = our {method}",
                    f"{mean:.4f} ± {std:.4f}",
                    ours_text,
                    ratio,
                    p,
                    label,
                ]
            )
    counts = pd.Series([r[-1] for r in rows]).value_counts().to_dict()
    intro = (
        f"Paper N = {n}"
        + (", its std converted from ddof 0 to ddof 1" if ddof0 else ", std as published (ddof 1)")
        + "; ours N = 30. "
        f"Of {len(rows)} cells: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + "."
    )
    return Section(table, title, headers, rows, [AGREEMENT_NOTE], intro)


def lyapunov_section(paper: dict, frame: pd.DataFrame) -> Section:
    headers = [
        "system",
        "paper column",
        "paper",
        "ours (method)",
        "ours mean [95% CI]",
        "paper value in our CI",
    ]
    rows = []
    for row in paper["lyapunov_id"]["rows"]:
        for column in paper["lyapunov_id"]["columns"]:
            if column == "ground_truth":
                method, values = (
                    "ground truth",
                    _column(frame, "linear-interp", row["system"], "id", "m.mle_truth"),
                )
            else:
                method = COLUMN_NOTES[column][0]
                values = _column(frame, method, row["system"], "id", "m.mle_reconstruction")
            s = summarise(values)
            inside = MISSING if s.n == 0 else ("yes" if s.ci_low <= row[column] <= s.ci_high else "no")
            ours = MISSING if s.n == 0 else f"{s.mean:.3f} [{s.ci_low:.3f}, {s.ci_high:.3f}]"
            rows.append([row["system"], column, fmt(row[column], 3), method, ours, inside])
    return Section(
        "lyapunov",
        "Maximal Lyapunov exponent, ID (paper Table Lyapunov)",
        headers,
        rows,
        [
            "Rosenstein estimate on L = 1000 samples (ours on the reconstruction itself; the paper "
            "re-integrated)."
        ],
        "The paper publishes means only, so the test is whether its value lies in the bootstrap CI of ours.",
    )


def _column(frame: pd.DataFrame, method: str, system: str, split: str, column: str) -> np.ndarray:
    if frame.empty or column not in frame:
        return np.array([])
    hit = frame[(frame.method == method) & (frame.system == system) & (frame.split == split)]
    return hit[column].to_numpy(dtype=float)


def sysid_section(paper: dict, frame: pd.DataFrame) -> Section:
    spec = paper["sysid_id"]
    n = int(spec["n_trials"])
    headers = [
        "system",
        "parameter",
        "paper MAPE % (±CI)",
        "ours pidm-dp",
        "midpoint floor",
        "ours / paper [95% CI]",
        "agreement",
    ]
    rows = []
    for row in spec["rows"]:
        values = _column(frame, "pidm-dp", row["system"], "id", f"m.mape.{row['parameter']}")
        floor = _column(frame, "pidm-dp", row["system"], "id", f"m.mape_midpoint.{row['parameter']}")
        s = summarise(values)
        std_paper = row["ci95"] / sps.t.ppf(0.975, n - 1) * np.sqrt(n)  # their CI is sem x t
        e = equivalence_from_summary(s.mean, s.std, s.n, row["mape"], std_paper, n, MARGIN)
        label = (
            "agrees"
            if e.equivalent
            else ("differs" if e.ratio_low > 1 or e.ratio_high < 1 else "cannot tell")
        )
        rows.append(
            [
                row["system"],
                row["parameter"],
                f"{row['mape']:.2f} ± {row['ci95']:.2f}",
                MISSING if s.n == 0 else f"{s.mean:.2f} [{s.ci_low:.2f}, {s.ci_high:.2f}]",
                fmt(float(np.nanmean(floor)), 2) if len(floor) else MISSING,
                MISSING
                if not np.isfinite(e.ratio)
                else f"{e.ratio:.2f} [{e.ratio_low:.2f}, {e.ratio_high:.2f}]",
                label if np.isfinite(e.ratio) else "cannot tell",
            ]
        )
    return Section(
        "sysid",
        "Implicit system identification, ID (paper Table sysid)",
        headers,
        rows,
        [AGREEMENT_NOTE, "Midpoint floor: the MAPE of always answering the training-range midpoint."],
        "The paper's estimate is the median of the first 300 steps of the parameter channels; ours too.",
    )


def ablation_section(paper: dict, ablation: pd.DataFrame) -> Section:
    from pidm_bench.render.ablation import ablation_label

    spec = paper["ablation_lambda"]
    headers = ["system", "lambda_base", "paper (N = 5)", "ours (N = 5) [95% CI]", "ours / paper"]
    rows = []
    for row in spec["rows"]:
        for lam, value in zip(spec["lambda_base"], row["rmse"], strict=True):
            s = summarise(
                _column(ablation, ablation_label("pidm-dp", lam), row["system"], "id", "m.rmse_paper")
            )
            rows.append(
                [
                    row["system"],
                    fmt(lam, 1),
                    fmt(value),
                    MISSING if s.n == 0 else f"{s.mean:.4f} [{s.ci_low:.4f}, {s.ci_high:.4f}]",
                    MISSING if s.n == 0 else fmt(s.mean / value, 2),
                ]
            )
    return Section(
        "ablation",
        "Physics weight ablation, ID (paper Table ablation)",
        headers,
        rows,
        ["The paper's lambda = 0 row is its unguided Pure AI; ours keeps the data guidance (pure-ai)."],
        "The paper publishes means of 5 trials only: no test of agreement is possible; the ratio is shown.",
    )


def timing_section(paper: dict, frame: pd.DataFrame) -> Section:
    spec = paper["timing_s_per_trajectory"]
    headers = ["system", "method", f"paper ({spec['hardware']}) s", "ours (CPU) s", "ours / paper"]
    rows = []
    for row in spec["rows"]:
        for column in spec["columns"]:
            method = COLUMN_NOTES[column][0]
            values = _times(frame, method, row["system"])
            mean, std = row[column]
            ours = float(np.mean(values)) if len(values) else float("nan")
            rows.append([row["system"], method, f"{mean:.2f} ± {std:.2f}", fmt(ours, 3), fmt(ours / mean, 3)])
    return Section(
        "timing",
        "Reconstruction time per trajectory (paper Table timing)",
        headers,
        rows,
        ["Ours: batch wall time / batch size on the machine in each record's provenance (2 CPU cores)."],
        "Different hardware and samplers (the paper: 1000 DDPM steps on a P100; ours: the cpu profile's "
        "strided sampler on a CPU): the ratio is not a test of the paper's timing.",
    )


def _times(frame: pd.DataFrame, method: str, system: str) -> np.ndarray:
    if frame.empty:
        return np.array([])
    return frame[(frame.method == method) & (frame.system == system)]["t.reconstruct_seconds"].to_numpy(
        dtype=float
    )


def floor_section(stats: pd.DataFrame) -> Section:
    """Where a method is above the better interpolation floor, with the evidence of why."""
    headers = ["method", "beats the floor on", "below the floor on"]
    rows = []
    if not stats.empty:
        judged = stats.dropna(subset=["below_floor"])
        for method, g in judged.groupby("method"):
            below = g[g.below_floor == 1.0]
            where = ", ".join(f"{r.system} {r.split}" for r in below.itertuples()) or "none"
            rows.append([method, f"{int((g.below_floor == 0).sum())} of {len(g)}", where])
    return Section(
        "floors",
        "Methods against the interpolation floors",
        headers,
        rows,
        [
            "The floor of a condition is the better of linear-interp and cubic-spline there (mean RMSE).",
            "Why a learned method stays below it is shown, on validation trials, in docs/tuning.md: its "
            "error "
            "by distance to the nearest observation and its learning curve over the training budget.",
        ],
        "A learned method below the floor on a condition does worse than drawing a line between the "
        "observations: it is marked in every table.",
    )


def write_reproduction(
    results_dir: Path, profile: str, out_dir: Path, require_clean: bool = False
) -> list[Path]:
    records = load_records(results_dir, profile)
    notes_dirty = dirty_note(records, require_clean)
    ablation_dir = Path(results_dir) / "ablation"
    ablation_records = load_records(ablation_dir, profile) if ablation_dir.is_dir() else []
    frame = latest(records_frame(records))
    ablation = latest(records_frame(ablation_records))
    stats = condition_stats(records)
    paper = paper_tables()
    verdict = Section(
        "verdict",
        "Verdict: what the paper's claims come to on this suite",
        VERDICT_HEADERS,
        verdict_rows(frame, ablation, load_cards(out_dir)),
        [
            "Effect sizes: ratio of mean RMSE over the same trials (< 1: the first method is more accurate) "
            "with a paired BCa bootstrap 95% CI; 'better' needs the CI below 1 and the paired Wilcoxon test "
            f"(Holm-adjusted within the claim) below {ALPHA:g}.",
            "Our pidm-dp, pure-ai, csdi, gru-ode and esn ran at the cpu profile, each tuned by the same "
            "procedure and budget on validation only (docs/tuning.md); enkf and enks are oracles (given the "
            "parameters); enkf-aug and enks-aug are not.",
        ],
        "Each claim from the paper's abstract, results and conclusion, tested on our frozen, paired trials.",
    )
    sections = [
        verdict,
        rmse_section(
            paper, stats, "grand_summary", "Reconstruction RMSE (paper Table grand summary)", ddof0=True
        ),
        rmse_section(
            paper, stats, "soa", "Extended state-of-the-art comparison (paper Table SOA)", ddof0=False
        ),
        lyapunov_section(paper, frame),
        sysid_section(paper, frame),
        ablation_section(paper, ablation),
        timing_section(paper, frame),
        floor_section(stats),
    ]
    footnotes = [
        f"[{mark}] {column} -> our {method}: {note}" for column, (method, mark, note) in COLUMN_NOTES.items()
    ]
    return write_document(
        out_dir,
        "reproduction",
        "Reproduction report: the paper's claims and tables beside pidm-bench",
        sections,
        [f"profile {profile}.", *footnotes, *GENERAL_NOTES, *records.notes(), *notes_dirty],
    )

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

from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from pidm_bench.render.aggregate import BEATS, BELOW, TIES, condition_row, condition_stats
from pidm_bench.render.claims import load_claims, paper_tables
from pidm_bench.render.formats import MISSING, PAPER_METHOD, Section, fmt, p_text, write_document
from pidm_bench.render.grading import rule_notes
from pidm_bench.render.guidance import HEADERS as GUIDANCE_HEADERS
from pidm_bench.render.guidance import NOTE as GUIDANCE_NOTE
from pidm_bench.render.guidance import guidance_rows
from pidm_bench.render.leaderboard import dirty_note
from pidm_bench.render.probabilistic import sweep_frame
from pidm_bench.render.verdict import HEADERS as VERDICT_HEADERS
from pidm_bench.render.verdict import chaotic_trials, evaluate, tally_text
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
    "Lyapunov: the paper re-integrated each method's ODE for 8,000-20,000 steps from the reconstructed "
    "first point; ours is the Rosenstein estimate on the reconstruction itself.",
    "The paper's '95% CI' of a MAPE is sem x t(0.975, n-1); ours is a BCa bootstrap.",
]
AGREES, CLOSE, DIFFERS, CANNOT_TELL = "agrees", "within 25%, differs", "differs", "cannot tell"
AGREEMENT_NOTE = (
    f"Agreement, one label per cell, in this order: '{AGREES}' when two one-sided Welch tests put our mean "
    f"within {MARGIN:.0%} of the paper's (TOST p < {ALPHA:g}) and the 95% CI of the ratio ours / paper "
    f"contains 1; '{CLOSE}' when TOST shows it within {MARGIN:.0%} but the CI excludes 1 (a real, small "
    f"difference); '{DIFFERS}' when the CI excludes 1 and TOST does not; otherwise '{CANNOT_TELL}' (a "
    "non-significant difference is not agreement). The paper's trials are not ours, so no paired test is "
    "possible."
)


def agreement_label(equivalent: bool, low: float, high: float) -> str:
    """The one label of a published number against ours (:data:`AGREEMENT_NOTE`)."""
    excludes_one = low > 1 or high < 1
    if equivalent:
        return CLOSE if excludes_one else AGREES
    return DIFFERS if excludes_one else CANNOT_TELL


def agreement(ours: pd.Series | None, mean: float, std: float, n: int) -> tuple[str, str, str]:
    """(ratio [CI], TOST p, label) of our condition row against a published mean and std."""
    if ours is None or not np.isfinite(ours["rmse_mean"]):
        return MISSING, MISSING, CANNOT_TELL
    e = equivalence_from_summary(
        float(ours["rmse_mean"]), float(ours["rmse_std"]), int(ours["n"]), mean, std, n, MARGIN
    )
    if not np.isfinite(e.ratio):
        return MISSING, MISSING, CANNOT_TELL
    label = agreement_label(e.equivalent, e.ratio_low, e.ratio_high)
    return f"{e.ratio:.2f} [{e.ratio_low:.2f}, {e.ratio_high:.2f}]", p_text(e.p_tost), label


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
        label = agreement_label(e.equivalent, e.ratio_low, e.ratio_high)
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
                label if np.isfinite(e.ratio) else CANNOT_TELL,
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
    """Each method against the better interpolation floor, in three states by a paired test."""
    headers = ["method", "beats the floor on", "ties it on", "below it on"]
    rows = []
    if not stats.empty:
        judged = stats.dropna(subset=["floor_state"])
        for method, g in judged.groupby("method"):

            def where(state: str, g: pd.DataFrame = g) -> str:
                hit = g[g.floor_state == state]
                return f"{len(hit)}: " + (
                    ", ".join(f"{r.system} {r.split}" for r in hit.itertuples()) or "none"
                )

            rows.append([method, where(BEATS), where(TIES), where(BELOW)])
    return Section(
        "floors",
        "Methods against the interpolation floors",
        headers,
        rows,
        [
            "The floor of a condition is the better of linear-interp and cubic-spline there (mean RMSE); "
            "each method is compared with it on the paired trials by the Wilcoxon test, Holm over the "
            f"methods of the condition, at {ALPHA:g}, the ratio of means and the median difference pointing "
            "the same way. A method that ties the floor is not above it.",
            "Why a learned method stays below it is shown, on validation trials, in docs/tuning.md: its "
            "error by distance to the nearest observation and its learning curve over the training budget.",
        ],
        "A method below the floor on a condition does worse than drawing a line between the observations.",
    )


BUDGET_NOTE = (
    "Budget check (column 'with the paper's PIDM-DP numbers'): each accuracy claim decided again with the "
    f"paper's own published PIDM-DP RMSE (Table grand summary, mean and std converted to ddof 1, N = 30) in "
    f"place of our {PAPER_METHOD} trials, against our trials of the other method: unpaired, so Welch's test "
    "and the delta-method CI of the ratio of means replace the paired ones. 'same' means the verdict does "
    "not depend on our CPU budget for PIDM-DP."
)


def inconsistency_section() -> Section:
    """Where the paper contradicts itself on a claim, beside the claim."""
    rows = [[c.text, c.where, c.inconsistency] for c in load_claims().claims if c.inconsistency]
    return Section(
        "inconsistencies",
        "Where the paper contradicts itself",
        ["claim of the paper", "where", "what the paper says elsewhere"],
        rows,
        ["Quotes and numbers are the paper's own (shared/paper/pidm-dp.tex and its tables)."],
        "Claims whose own text, tables or captions disagree with each other, named where the report meets "
        "them.",
    )


def guidance_section(frame: pd.DataFrame) -> Section:
    """Per method and system: the reverse steps per trial the guided samplers ran unguided."""
    return Section(
        "guidance",
        "Guidance health: steps whose physics and data guidance was dropped",
        GUIDANCE_HEADERS,
        guidance_rows(frame),
        [GUIDANCE_NOTE],
        "How often the guided methods ran unguided: the claim that the linear schedule prevents gradient "
        "explosions is tested on the first count.",
    )


def fixed_point_note(cards: dict) -> str:
    """The share of Lorenz-63 test trajectories that settle on a fixed point, by the spectrum."""
    card = cards.get("lorenz63")
    if card is None:
        return "Regimes of the test trajectories: see the dynamics cards (pidm-bench dynamics)."
    shares = []
    for split in ("id", "ood"):
        counts = card.splits[split].label_counts
        total = sum(counts.values())
        shares.append(f"{counts.get('fixed_point', 0)} of {total} {split.upper()}")
        chaotic = len(chaotic_trials(cards, "lorenz63", split) or [])
        shares[-1] += f" ({chaotic} chaotic)"
    return (
        "Lorenz-63 test trajectories that settle on a fixed point by their Lyapunov spectrum (dynamics "
        "card): "
        + ", ".join(shares)
        + ". RMSE means mix regimes; the Lyapunov claims use the spectrum-chaotic trials only."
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
    cards = load_cards(out_dir)
    claims = evaluate(frame, ablation, cards, sweep_frame(results_dir, profile))
    verdict = Section(
        "verdict",
        "Verdict: what the paper's claims come to on this suite",
        VERDICT_HEADERS,
        [c.row() for c in claims],
        [
            *rule_notes(),
            "Effect sizes: ratio of mean RMSE over the same trials (< 1: the first method is more accurate). "
            "Holm adjusts within each claim; a claim on one condition has one test, so its p is the raw one; "
            "the ablation's claims (N = 5) are judged by the CI alone, since no Wilcoxon p can reach "
            f"{ALPHA:g} there.",
            BUDGET_NOTE,
            "Our pidm-dp, pure-ai, csdi, gru-ode, esn, sda and 4dvar ran at the cpu profile, each tuned "
            "by the same procedure and budget on validation only (docs/tuning.md); enkf, enks and ienks "
            "are oracles (given the parameters); enkf-aug, enks-aug and ienks-aug are not.",
        ],
        f"The verdict's {len(claims)} rows: the paper's quantitative and comparative claims, what "
        "its learned prior adds over 4D-Var, what its physics adds over score-based data assimilation "
        "(SDA), whether its samples are calibrated (the probabilistic sweep), which method has the best CRPS "
        "where none is handed the truth, and its claims about stiff "
        "and hyperchaotic systems asked again on systems where those premises hold, tested on our "
        "frozen, paired trials. " + tally_text(claims) + ".",
    )
    sections = [
        verdict,
        inconsistency_section(),
        guidance_section(frame),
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
    notes = [*GENERAL_NOTES, fixed_point_note(cards)]
    return write_document(
        out_dir,
        "reproduction",
        "Reproduction report: the paper's claims and tables beside pidm-bench",
        sections,
        [f"profile {profile}.", *footnotes, *notes, *records.notes(), *notes_dirty],
    )
